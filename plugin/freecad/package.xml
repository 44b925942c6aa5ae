<?xml version="1.0" encoding="UTF-8" standalone="no" ?>
<package format="1" xmlns="https://wiki.freecad.org/Package_Metadata">
  <name>GripDesign</name>
  <description>One 3-finger gripper for a whole family of parts: select solids, solve for the
    common force-closure grasp (Sintov and Shapiro), and insert the gripper around a part: fingers
    rebuilt as editable Part solids, with the palm and slides or the centric gripper's body and jaws.
    Runs the gripdesign command-line tool as a subprocess.</description>
  <version>0.1.0</version>
  <maintainer email="">gripdesign developers</maintainer>
  <license>MIT</license>
  <icon>icons/GripDesign.svg</icon>
  <content>
    <workbench>
      <name>GripDesign</name>
      <classname>GripDesignWorkbench</classname>
      <subdirectory>./</subdirectory>
      <icon>icons/GripDesign.svg</icon>
      <freecadmin>0.20.0</freecadmin>
    </workbench>
  </content>
</package>
