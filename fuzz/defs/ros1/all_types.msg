# lfdpipe_test/AllTypes (ROS 1): every primitive as a scalar, a fixed array T[3] and a
# variable array T[], plus nested messages. Constants are not fields.
int32 ANSWER=42
uint8 MODE_FAST=1
float64 RATIO=0.5
string GREETING=hello world

Header header
bool f_bool
byte f_byte      # int8 on the wire (deprecated alias)
char f_char      # uint8 on the wire (deprecated alias)
int8 f_int8
uint8 f_uint8
int16 f_int16
uint16 f_uint16
int32 f_int32
uint32 f_uint32
int64 f_int64
uint64 f_uint64
float32 f_float32
float64 f_float64
string f_string
time f_time
duration f_duration

bool[3] fa_bool
byte[3] fa_byte
char[3] fa_char
int8[3] fa_int8
uint8[3] fa_uint8
int16[3] fa_int16
uint16[3] fa_uint16
int32[3] fa_int32
uint32[3] fa_uint32
int64[3] fa_int64
uint64[3] fa_uint64
float32[3] fa_float32
float64[3] fa_float64
string[3] fa_string
time[3] fa_time
duration[3] fa_duration

bool[] va_bool
byte[] va_byte
char[] va_char
int8[] va_int8
uint8[] va_uint8
int16[] va_int16
uint16[] va_uint16
int32[] va_int32
uint32[] va_uint32
int64[] va_int64
uint64[] va_uint64
float32[] va_float32
float64[] va_float64
string[] va_string
time[] va_time
duration[] va_duration

Nested nested
Nested[] nested_list
Nested[2] nested_fixed
geometry_msgs/Point point
================================================================================
MSG: std_msgs/Header
uint32 seq
time stamp
string frame_id
================================================================================
MSG: lfdpipe_test/Nested
# A nested message, itself nesting another.
uint8 KIND_POINT=1
string label
float64 x
int32[] values
time stamp
Inner inner
================================================================================
MSG: lfdpipe_test/Inner
float32 w
uint8[] blob
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
