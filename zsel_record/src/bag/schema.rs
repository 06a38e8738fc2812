//! The rosbag2 schema of a message type: its `package/msg/Name` and its `ros2msg` definition
//! (the full `.msg` text with dependencies), checked before it is written into a bag.

use zsel_msgs::RosMessage;

use super::BagError;

/// Schema encoding rosbag2 uses for `.msg` definitions.
pub const SCHEMA_ENCODING: &str = "ros2msg";
/// Message encoding of every rosbag2 channel we write.
pub const MESSAGE_ENCODING: &str = "cdr";

/// A message type as it is registered in a bag.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Schema {
    /// `package/msg/Name`.
    pub type_name: String,
    /// The `ros2msg` text: the type's `.msg` and every dependency after a `===` separator.
    pub definition: String,
}

impl Schema {
    /// The schema of a wire type, checked (see [`Schema::new`]).
    pub fn of<M: RosMessage>() -> Result<Schema, BagError> {
        Schema::new(M::TYPE_NAME, M::DEFINITION)
    }

    /// A schema from a type name and definition: the name must be `package/msg/Name` and the
    /// definition non-empty, since rosbags and `ros2 bag play` need both to decode the topic.
    pub fn new(type_name: &str, definition: &str) -> Result<Schema, BagError> {
        let parts: Vec<&str> = type_name.split('/').collect();
        let valid_part =
            |p: &str| !p.is_empty() && p.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        if parts.len() != 3 || parts[1] != "msg" || !parts.iter().all(|p| valid_part(p)) {
            return Err(BagError::BadSchema {
                type_name: type_name.to_string(),
                reason: "a type name must be package/msg/Name".to_string(),
            });
        }
        if definition.trim().is_empty() {
            return Err(BagError::BadSchema {
                type_name: type_name.to_string(),
                reason: "the ros2msg definition is empty".to_string(),
            });
        }
        Ok(Schema {
            type_name: type_name.to_string(),
            definition: definition.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checks_names_and_definitions() {
        assert!(Schema::new("std_msgs/msg/String", "string data\n").is_ok());
        for bad in [
            "std_msgs/String",
            "std_msgs/srv/String",
            "/msg/String",
            "std msgs/msg/String",
        ] {
            let err = Schema::new(bad, "string data").unwrap_err().to_string();
            assert!(
                err.contains(bad) && err.contains("package/msg/Name"),
                "{err}"
            );
        }
        assert!(Schema::new("std_msgs/msg/String", " \n")
            .unwrap_err()
            .to_string()
            .contains("empty"));
    }
}
