//! ROS message definitions: parsing `.msg` texts (ROS 1 `ros1msg` and ROS 2 `ros2msg`, with
//! their dependent types after `====` lines) into a registry of resolved types, and the
//! standard definitions bundled for recordings that carry none.

mod bundled;
mod parse;

pub use bundled::standard_definition;
pub use parse::{parse_bundle, ArrayKind, Dialect, FieldDef, MsgDef, Prim, Registry, TypeRef};
