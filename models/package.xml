<?xml version="1.0"?>
<package format="2">
  <name>egrasp_models</name>
  <version>0.1.0</version>
  <description>
    Drake models of egrasp-drake: arms (elfin5, ur10_class), grippers (ag95,
    robotiq_2f85), the d455 camera body, the environment (table,
    inclined_board, bin) and the objects of the paper. Everything loads
    offline; nothing refers to Drake's remote model package.
  </description>
  <maintainer email="dev@egrasp-drake.invalid">egrasp-drake developers</maintainer>
  <license>BSD-3-Clause</license>
</package>
