# fuzz_msgs/Edge (ROS 1): an empty message, a message holding only an empty one (no bytes
# on the wire) and a fixed array of it, a bounded array, time/duration arrays, arrays of a
# nested message, zero-length fixed arrays. (`Empty[]` and `Empty[2]` would belong here too,
# but they hit known bug DEC-3, fuzz/README.md.)
Empty e
Wrap w
Wrap[2] ws
Header header
uint8[0] z
float64[0] zf
int32[<=3] b
duration[] d
time[2] t
bool[2] flags
Inner[] inners
================================================================================
MSG: fuzz_msgs/Empty
================================================================================
MSG: fuzz_msgs/Wrap
Empty e
================================================================================
MSG: fuzz_msgs/Inner
Empty e
byte[] i8s
uint16[2] u16s
string[] names
================================================================================
MSG: std_msgs/Header
uint32 seq
time stamp
string frame_id
