# fuzz_msgs/Edge (ROS 2): an empty message (one placeholder byte in CDR), a message holding
# only an empty one and a fixed array of it, bounded arrays and strings, duration arrays,
# arrays of a nested message, zero-length fixed arrays. (`Empty[]` and `Empty[2]` would
# belong here too, but they hit known bug DEC-3, fuzz/README.md.)
Empty e
Wrap w
Wrap[2] ws
std_msgs/Header header
uint8[0] z
float64[0] zf
int32[<=3] b
string<=4 s
string<=3[<=2] bs
builtin_interfaces/Duration[] d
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
int8[] i8s
uint16[2] u16s
string[] names
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
