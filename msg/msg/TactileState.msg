# Fingertip taxel readings of one hand at one instant (the tactile_msgs convention).
# One entry per fingertip: name = thumb|index|middle|ring|little by default, 12 values each.
std_msgs/Header header
sensor_msgs/ChannelFloat32[] sensors
