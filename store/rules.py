"""The search rules: the SQL predicate a labeling must meet for some allowed template to build it.

A template whose jaws close along fixed directions (centric3: three jaws 120 deg apart in the
plane normal to the gripper axis) can only hold a grasp whose inward contact normals make at
least a certain angle pairwise; the search reads only the labelings some allowed template can
build (docs/gripper.md, "Search rules"). The predicate is stated on the stored feature columns.
"""
from __future__ import annotations

import math

from gripdesign.engine.errors import GripError
from gripdesign.store.statements import all_of, any_of, statement

def check_solve_templates(settings, origin=None) -> list[str]:
    """The allowed templates, validated before the search starts (a bad name is refused early)."""
    from gripdesign.store.templates import project_templates, template_series

    names = project_templates(settings, origin)
    for n in names:
        template_series(settings, n, None, origin)
    if not names:
        raise GripError("gripper.templates is empty", origin)
    return names


# ----------------------------------------------------------------------------- search rules

SEARCH_SLACK_DEG = 15.0  # deg each stored contact normal may move in verification (docs/gripper.md "Search rules")


def fixed_jaw_rule(mu: float, slack_deg: float = SEARCH_SLACK_DEG) -> float | None:
    """rad: the least angle two inward contact normals of a grasp may make for 120-deg jaws
    to close inside both friction cones (120 deg - 2 atan(mu)), less 2 x slack for the
    normals' move in verification; None when that leaves no rule (<= 0)."""
    least = 2.0 * math.pi / 3.0 - 2.0 * math.atan(mu) - 2.0 * math.radians(slack_deg)
    return least if least > 0.0 else None


def pair_cosines_sql() -> tuple[str, str, str]:
    """SQL (on a labelings row) of cos(angle(u_i, u_j)) for the pairs (1,2), (2,3), (1,3).

    In the triangle frame (n_f = z, a_1 = unit(p2 - p1) = x) the inward normal u_i has
    polar angle phi_i and azimuth psi_i = angle(a_i) + theta_i, with a_2 at pi - gamma2 and
    a_3 at pi + gamma1 (docs/grasp-rules.md's features), so cos(angle(u_i, u_j)) =
    sin phi_i sin phi_j cos(psi_i - psi_j) + cos phi_i cos phi_j, with
    cos(psi_1 - psi_2) = -cos(theta1 - theta2 + gamma2), cos(psi_2 - psi_3) =
    cos(theta2 - theta3 - gamma1 - gamma2), cos(psi_1 - psi_3) = -cos(theta1 - theta3 - gamma1)."""
    def pair(i, j, azimuth):
        return f"(sin(phi{i}) * sin(phi{j}) * ({azimuth}) + cos(phi{i}) * cos(phi{j}))"

    return (pair(1, 2, "-cos(theta1 - theta2 + gamma2)"), pair(2, 3, "cos(theta2 - theta3 - gamma1 - gamma2)"),
            pair(1, 3, "-cos(theta1 - theta3 - gamma1)"))


def search_rule(settings, origin=None) -> str | None:
    """The SQL predicate a labeling must meet for some allowed template to build it, or None
    when some allowed template admits every grasp (free closing directions)."""
    from gripdesign.store.templates import template_series

    rules = []
    for name in check_solve_templates(settings, origin):
        spec = template_series(settings, name, None, origin)[0].spec
        if spec.free_directions:
            return None  # every force-closure grasp closes inside its cones at the contact plane's axis
        least = fixed_jaw_rule(settings.grasp.mu)
        if least is None:
            return None
        bound = math.cos(least) + 1e-9
        rules.append(all_of(f"{c} <= {bound!r}" for c in pair_cosines_sql()))
    return any_of(dict.fromkeys(rules)) if rules else None


def search_view(view_sql: str, settings, origin=None) -> str:
    """The labelings the search reads: `view_sql` restricted to what some allowed template can
    build (search_rule); unchanged when every grasp may be built."""
    rule = search_rule(settings, origin)
    return view_sql if rule is None else statement("search_rule_view", view=view_sql, rule=rule)
