# lfdpipe_test/AllTypes (ROS 2): every primitive as a scalar, a fixed array T[3], a
# variable array T[] and a bounded array T[<=5], bounded strings, nested messages.
int32 ANSWER=42
uint8 MODE_FAST=1
float64 RATIO=0.5
string GREETING="hello world"

std_msgs/Header header
bool f_bool
byte f_byte      # octet
char f_char      # uint8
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
string<=10 f_bstring
builtin_interfaces/Time f_time
builtin_interfaces/Duration f_duration
int32 f_with_default 7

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
string<=10[3] fa_bstring
builtin_interfaces/Time[3] fa_time
builtin_interfaces/Duration[3] fa_duration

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
string<=10[] va_bstring
builtin_interfaces/Time[] va_time
builtin_interfaces/Duration[] va_duration

bool[<=5] ba_bool
byte[<=5] ba_byte
char[<=5] ba_char
int8[<=5] ba_int8
uint8[<=5] ba_uint8
int16[<=5] ba_int16
uint16[<=5] ba_uint16
int32[<=5] ba_int32
uint32[<=5] ba_uint32
int64[<=5] ba_int64
uint64[<=5] ba_uint64
float32[<=5] ba_float32
float64[<=5] ba_float64
string[<=5] ba_string
string<=10[<=5] ba_bstring
builtin_interfaces/Time[<=5] ba_time
builtin_interfaces/Duration[<=5] ba_duration

Nested nested
Nested[] nested_list
Nested[2] nested_fixed
Nested[<=3] nested_bounded
geometry_msgs/Point point
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: builtin_interfaces/Duration
int32 sec
uint32 nanosec
================================================================================
MSG: lfdpipe_test/Nested
# A nested message, itself nesting another.
uint8 KIND_POINT=1
string label
float64 x
int32[] values
builtin_interfaces/Time stamp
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
