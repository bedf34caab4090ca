# Start or end of a grasp.
std_msgs/Header header
uint8 START=0
uint8 END=1
uint8 event
uint64 grasp_id
