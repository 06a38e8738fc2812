//! Compile-time assembly of message definitions in rosbag2's `ros2msg` layout: the type's own
//! `.msg` text, then each dependency after a line of 80 `=` and `MSG: package/Name`.

/// The text of one `.msg` file, by `package/Name`: ours from `msg/`, standard ones from `upstream/`.
macro_rules! msg_text {
    (builtin_interfaces/Time) => {
        include_str!("../upstream/builtin_interfaces/msg/Time.msg")
    };
    (builtin_interfaces/Duration) => {
        include_str!("../upstream/builtin_interfaces/msg/Duration.msg")
    };
    (std_msgs/Header) => {
        include_str!("../upstream/std_msgs/msg/Header.msg")
    };
    (std_msgs/String) => {
        include_str!("../upstream/std_msgs/msg/String.msg")
    };
    (sensor_msgs/Image) => {
        include_str!("../upstream/sensor_msgs/msg/Image.msg")
    };
    (geometry_msgs/Vector3) => {
        include_str!("../upstream/geometry_msgs/msg/Vector3.msg")
    };
    (geometry_msgs/Twist) => {
        include_str!("../upstream/geometry_msgs/msg/Twist.msg")
    };
    (geometry_msgs/Point) => {
        include_str!("../upstream/geometry_msgs/msg/Point.msg")
    };
    (geometry_msgs/Quaternion) => {
        include_str!("../upstream/geometry_msgs/msg/Quaternion.msg")
    };
    (geometry_msgs/Pose) => {
        include_str!("../upstream/geometry_msgs/msg/Pose.msg")
    };
    (geometry_msgs/PoseStamped) => {
        include_str!("../upstream/geometry_msgs/msg/PoseStamped.msg")
    };
    (zsel_msgs/NavAction) => {
        include_str!("../msg/NavAction.msg")
    };
    (zsel_msgs/NavStatus) => {
        include_str!("../msg/NavStatus.msg")
    };
    (zsel_msgs/AudioClip) => {
        include_str!("../msg/AudioClip.msg")
    };
    (zsel_msgs/EpisodeInfo) => {
        include_str!("../msg/EpisodeInfo.msg")
    };
    (zsel_msgs/EpisodeResult) => {
        include_str!("../msg/EpisodeResult.msg")
    };
}

/// Implements `RosMessage` for a type: its `package/Name`, then its dependencies in the order
/// rosbag2 writes them (depth first, each package/Name set sorted, each type once).
macro_rules! ros_message {
    ($ty:ty, $pkg:ident/$name:ident $(, $dpkg:ident/$dname:ident)*) => {
        impl $crate::RosMessage for $ty {
            const TYPE_NAME: &'static str = concat!(stringify!($pkg), "/msg/", stringify!($name));
            const DEFINITION: &'static str = concat!(
                msg_text!($pkg/$name)
                $(,
                    "\n",
                    "================================================================================\n",
                    "MSG: ", stringify!($dpkg), "/", stringify!($dname), "\n",
                    msg_text!($dpkg/$dname)
                )*
            );
        }
    };
}
