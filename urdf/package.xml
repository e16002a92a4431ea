<?xml version="1.0"?>
<!-- Lets package://cubli_drake/... resolve to this folder (Drake's PackageMap). -->
<package format="2">
  <name>cubli_drake</name>
  <version>0.1.0</version>
  <description>Robot models of cubli-drake: cube1d, cubli_usp, cubli_eth.</description>
  <maintainer email="dev@cubli-drake.invalid">cubli-drake developers</maintainer>
  <license>BSD-3-Clause</license>
</package>
