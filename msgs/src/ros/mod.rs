//! The DDS plumbing both zsel nodes share (feature `ros`): a context on the `ROS_DOMAIN_ID`
//! domain, ROS 2's QoS profiles, typed topics with remapping, `--ros-args` and ROS 2
//! parameter files. The nodes' own logic stays in their libraries.

pub mod args;
pub mod context;
pub mod params;
pub mod qos;
pub mod topic;

pub use args::{split_ros_args, Remap, RosArgs};
pub use context::{context_for_domain, context_from_env, domain_id_from_env, DOMAIN_ID_VAR};
pub use params::{ParamDecl, ParamKind, ParamValue, Params};
pub use topic::{message_type_name, publisher, subscription, TopicNames};
