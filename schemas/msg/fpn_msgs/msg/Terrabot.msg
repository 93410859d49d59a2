# TerraSentia drive-mode message (fpn_msgs/Terrabot), as published on /terrasentia/nav_mode.
# drive_mode: 2 = autonomous, 1 = manual.
Header header
int8 datalog_switch
int8 drive_mode
int8 robot_controller_selection
