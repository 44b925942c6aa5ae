"""The workflows: what each command does, step by step, over the storage (gripdesign.store) and the
computation (gripdesign.engine). docs/internals.md, "Layers".
"""
