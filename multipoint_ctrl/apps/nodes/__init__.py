"""Robot nodes: the points file that configures them and the Panda's LCM node (``multipoint-ctrl lcm``)."""
