//! geometry_msgs: velocities for a real base (Twist) and the simulated robot's pose.

use crate::std_msgs::Header;
use serde::{Deserialize, Serialize};

/// geometry_msgs/Vector3: a vector in free space.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// geometry_msgs/Twist: linear (m/s) and angular (rad/s) velocity, the `cmd_vel` message.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    pub linear: Vector3,
    pub angular: Vector3,
}

/// geometry_msgs/Point: a position in free space.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// geometry_msgs/Quaternion: an orientation (x, y, z, w).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Default for Quaternion {
    /// The identity rotation, as the .msg's defaults say.
    fn default() -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

impl Quaternion {
    /// A rotation by `yaw` radians about +z (counter-clockwise seen from above).
    pub fn from_yaw(yaw: f64) -> Quaternion {
        let (s, c) = (yaw * 0.5).sin_cos();
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }
    }

    /// The rotation's yaw about +z, radians in (-pi, pi].
    pub fn yaw(&self) -> f64 {
        (2.0 * (self.w * self.z + self.x * self.y))
            .atan2(1.0 - 2.0 * (self.y * self.y + self.z * self.z))
    }
}

/// geometry_msgs/Pose: position and orientation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

/// geometry_msgs/PoseStamped: a pose in a frame at a time (the simulated robot's `pose`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    pub header: Header,
    pub pose: Pose,
}

ros_message!(Vector3, geometry_msgs / Vector3);
ros_message!(Twist, geometry_msgs / Twist, geometry_msgs / Vector3);
ros_message!(Point, geometry_msgs / Point);
ros_message!(Quaternion, geometry_msgs / Quaternion);
ros_message!(
    Pose,
    geometry_msgs / Pose,
    geometry_msgs / Point,
    geometry_msgs / Quaternion
);
ros_message!(
    PoseStamped,
    geometry_msgs / PoseStamped,
    geometry_msgs / Pose,
    geometry_msgs / Point,
    geometry_msgs / Quaternion,
    std_msgs / Header,
    builtin_interfaces / Time
);
