//! `RosMessage::DEFINITION` against the .msg files: each type's text followed by its
//! dependencies, found here by parsing the field types the way rosbag2 does (set-ordered,
//! depth first, each type once), so a missing or extra dependency in the code fails.

use std::collections::BTreeSet;
use zsel_msgs::{builtin_interfaces, geometry_msgs, sensor_msgs, std_msgs, RosMessage};
use zsel_msgs::{AudioClip, EpisodeInfo, EpisodeResult, NavAction, NavStatus};

/// Every .msg file this crate knows, by `package/Name`.
fn msg_file(name: &str) -> &'static str {
    match name {
        "builtin_interfaces/Time" => include_str!("../upstream/builtin_interfaces/msg/Time.msg"),
        "builtin_interfaces/Duration" => {
            include_str!("../upstream/builtin_interfaces/msg/Duration.msg")
        }
        "std_msgs/Header" => include_str!("../upstream/std_msgs/msg/Header.msg"),
        "std_msgs/String" => include_str!("../upstream/std_msgs/msg/String.msg"),
        "sensor_msgs/Image" => include_str!("../upstream/sensor_msgs/msg/Image.msg"),
        "geometry_msgs/Vector3" => include_str!("../upstream/geometry_msgs/msg/Vector3.msg"),
        "geometry_msgs/Twist" => include_str!("../upstream/geometry_msgs/msg/Twist.msg"),
        "geometry_msgs/Point" => include_str!("../upstream/geometry_msgs/msg/Point.msg"),
        "geometry_msgs/Quaternion" => include_str!("../upstream/geometry_msgs/msg/Quaternion.msg"),
        "geometry_msgs/Pose" => include_str!("../upstream/geometry_msgs/msg/Pose.msg"),
        "geometry_msgs/PoseStamped" => {
            include_str!("../upstream/geometry_msgs/msg/PoseStamped.msg")
        }
        "zsel_msgs/NavAction" => include_str!("../msg/NavAction.msg"),
        "zsel_msgs/NavStatus" => include_str!("../msg/NavStatus.msg"),
        "zsel_msgs/AudioClip" => include_str!("../msg/AudioClip.msg"),
        "zsel_msgs/EpisodeInfo" => include_str!("../msg/EpisodeInfo.msg"),
        "zsel_msgs/EpisodeResult" => include_str!("../msg/EpisodeResult.msg"),
        other => panic!("no .msg file for {other}"),
    }
}

const PRIMITIVES: &[&str] = &[
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring",
];

/// Field and constant lines of a .msg: (type without array/bound suffix, rest of line).
fn fields(text: &str) -> Vec<(String, String)> {
    text.lines()
        .map(|l| l.split('#').next().unwrap_or("").trim())
        .filter(|l| !l.is_empty())
        .map(|l| {
            let (ty, rest) = l
                .split_once(char::is_whitespace)
                .unwrap_or_else(|| panic!("bad .msg line {l:?}"));
            let base = ty.split(['[', '<']).next().unwrap().to_string();
            (base, rest.trim().to_string())
        })
        .collect()
}

/// The complex types a .msg uses, qualified with `package` when written bare (as rosbag2 does).
fn dependencies(package: &str, text: &str) -> BTreeSet<String> {
    fields(text)
        .into_iter()
        .filter(|(ty, _)| !PRIMITIVES.contains(&ty.as_str()))
        .map(|(ty, _)| {
            if ty.contains('/') {
                ty
            } else {
                format!("{package}/{ty}")
            }
        })
        .collect()
}

fn expected_definition(type_name: &str) -> String {
    fn append(name: &str, seen: &mut BTreeSet<String>) -> String {
        let text = msg_file(name);
        let package = name.split('/').next().unwrap();
        let mut out = text.to_string();
        for dep in dependencies(package, text) {
            if seen.insert(dep.clone()) {
                out.push('\n');
                out.push_str(&"=".repeat(80));
                out.push_str(&format!("\nMSG: {dep}\n"));
                out.push_str(&append(&dep, seen));
            }
        }
        out
    }
    let (package, rest) = type_name
        .split_once("/msg/")
        .expect("TYPE_NAME is package/msg/Name");
    append(&format!("{package}/{rest}"), &mut BTreeSet::new())
}

fn check<T: RosMessage>(type_name: &str, mangled: &str) {
    assert_eq!(T::TYPE_NAME, type_name);
    assert_eq!(T::dds_type_name(), mangled);
    assert_eq!(
        T::DEFINITION,
        expected_definition(T::TYPE_NAME),
        "DEFINITION of {type_name}"
    );
}

#[test]
fn definitions_follow_the_msg_files() {
    check::<builtin_interfaces::Time>(
        "builtin_interfaces/msg/Time",
        "builtin_interfaces::msg::dds_::Time_",
    );
    check::<builtin_interfaces::Duration>(
        "builtin_interfaces/msg/Duration",
        "builtin_interfaces::msg::dds_::Duration_",
    );
    check::<std_msgs::Header>("std_msgs/msg/Header", "std_msgs::msg::dds_::Header_");
    check::<std_msgs::String>("std_msgs/msg/String", "std_msgs::msg::dds_::String_");
    check::<sensor_msgs::Image>("sensor_msgs/msg/Image", "sensor_msgs::msg::dds_::Image_");
    check::<geometry_msgs::Vector3>(
        "geometry_msgs/msg/Vector3",
        "geometry_msgs::msg::dds_::Vector3_",
    );
    check::<geometry_msgs::Twist>(
        "geometry_msgs/msg/Twist",
        "geometry_msgs::msg::dds_::Twist_",
    );
    check::<geometry_msgs::Point>(
        "geometry_msgs/msg/Point",
        "geometry_msgs::msg::dds_::Point_",
    );
    check::<geometry_msgs::Quaternion>(
        "geometry_msgs/msg/Quaternion",
        "geometry_msgs::msg::dds_::Quaternion_",
    );
    check::<geometry_msgs::Pose>("geometry_msgs/msg/Pose", "geometry_msgs::msg::dds_::Pose_");
    check::<geometry_msgs::PoseStamped>(
        "geometry_msgs/msg/PoseStamped",
        "geometry_msgs::msg::dds_::PoseStamped_",
    );
    check::<NavAction>(
        "zsel_msgs/msg/NavAction",
        "zsel_msgs::msg::dds_::NavAction_",
    );
    check::<NavStatus>(
        "zsel_msgs/msg/NavStatus",
        "zsel_msgs::msg::dds_::NavStatus_",
    );
    check::<AudioClip>(
        "zsel_msgs/msg/AudioClip",
        "zsel_msgs::msg::dds_::AudioClip_",
    );
    check::<EpisodeInfo>(
        "zsel_msgs/msg/EpisodeInfo",
        "zsel_msgs::msg::dds_::EpisodeInfo_",
    );
    check::<EpisodeResult>(
        "zsel_msgs/msg/EpisodeResult",
        "zsel_msgs::msg::dds_::EpisodeResult_",
    );
}

#[test]
fn image_definition_has_rosbag2_layout() {
    let d = sensor_msgs::Image::DEFINITION;
    let sep = format!("\n{}\n", "=".repeat(80));
    let parts: Vec<&str> = d.split(&sep).collect();
    assert_eq!(parts.len(), 3, "{d}");
    assert!(parts[0].contains("uint8[] data"));
    assert!(parts[1].starts_with("MSG: std_msgs/Header\n"));
    assert!(parts[2].starts_with("MSG: builtin_interfaces/Time\n"));
}

/// The Rust struct's fields, in order, from its CDR-independent serde field names; they must
/// be the .msg's fields in .msg order (constants excluded).
fn msg_field_names(name: &str) -> Vec<String> {
    fields(msg_file(name))
        .into_iter()
        .filter(|(_, rest)| !rest.contains('='))
        .map(|(_, rest)| rest.split_whitespace().next().unwrap().to_string())
        .collect()
}

/// Field names as serde sees them, in declaration order, via a recording serializer.
mod field_order {
    use serde::ser::{self, Impossible, Serialize, SerializeStruct, Serializer};
    use std::fmt;

    #[derive(Debug)]
    pub struct Stop(String);
    impl fmt::Display for Stop {
        fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str(&self.0)
        }
    }
    impl std::error::Error for Stop {}
    impl ser::Error for Stop {
        fn custom<T: fmt::Display>(m: T) -> Self {
            Stop(m.to_string())
        }
    }

    pub fn of<T: Serialize>(value: &T) -> Vec<String> {
        let mut names = Vec::new();
        value.serialize(Names(&mut names)).expect("a struct");
        names
    }

    struct Names<'a>(&'a mut Vec<String>);
    struct Fields<'a>(&'a mut Vec<String>);

    impl SerializeStruct for Fields<'_> {
        type Ok = ();
        type Error = Stop;
        fn serialize_field<V: ?Sized + Serialize>(
            &mut self,
            key: &'static str,
            _: &V,
        ) -> Result<(), Stop> {
            self.0.push(key.to_string());
            Ok(())
        }
        fn end(self) -> Result<(), Stop> {
            Ok(())
        }
    }

    macro_rules! not_a_struct {
        ($($f:ident($($t:ty),*)),*) => { $(fn $f(self, $(_: $t),*) -> Result<(), Stop> { Err(Stop("not a struct".into())) })* };
    }

    impl<'a> Serializer for Names<'a> {
        type Ok = ();
        type Error = Stop;
        type SerializeSeq = Impossible<(), Stop>;
        type SerializeTuple = Impossible<(), Stop>;
        type SerializeTupleStruct = Impossible<(), Stop>;
        type SerializeTupleVariant = Impossible<(), Stop>;
        type SerializeMap = Impossible<(), Stop>;
        type SerializeStruct = Fields<'a>;
        type SerializeStructVariant = Impossible<(), Stop>;
        fn serialize_struct(self, _: &'static str, _: usize) -> Result<Fields<'a>, Stop> {
            Ok(Fields(self.0))
        }
        not_a_struct!(
            serialize_bool(bool),
            serialize_i8(i8),
            serialize_i16(i16),
            serialize_i32(i32),
            serialize_i64(i64),
            serialize_u8(u8),
            serialize_u16(u16),
            serialize_u32(u32),
            serialize_u64(u64),
            serialize_f32(f32),
            serialize_f64(f64),
            serialize_char(char),
            serialize_str(&str),
            serialize_bytes(&[u8]),
            serialize_none(),
            serialize_unit(),
            serialize_unit_struct(&'static str),
            serialize_unit_variant(&'static str, u32, &'static str)
        );
        fn serialize_some<V: ?Sized + Serialize>(self, _: &V) -> Result<(), Stop> {
            Err(Stop("not a struct".into()))
        }
        fn serialize_newtype_struct<V: ?Sized + Serialize>(
            self,
            _: &'static str,
            _: &V,
        ) -> Result<(), Stop> {
            Err(Stop("not a struct".into()))
        }
        fn serialize_newtype_variant<V: ?Sized + Serialize>(
            self,
            _: &'static str,
            _: u32,
            _: &'static str,
            _: &V,
        ) -> Result<(), Stop> {
            Err(Stop("not a struct".into()))
        }
        fn serialize_seq(self, _: Option<usize>) -> Result<Self::SerializeSeq, Stop> {
            Err(Stop("not a struct".into()))
        }
        fn serialize_tuple(self, _: usize) -> Result<Self::SerializeTuple, Stop> {
            Err(Stop("not a struct".into()))
        }
        fn serialize_tuple_struct(
            self,
            _: &'static str,
            _: usize,
        ) -> Result<Self::SerializeTupleStruct, Stop> {
            Err(Stop("not a struct".into()))
        }
        fn serialize_tuple_variant(
            self,
            _: &'static str,
            _: u32,
            _: &'static str,
            _: usize,
        ) -> Result<Self::SerializeTupleVariant, Stop> {
            Err(Stop("not a struct".into()))
        }
        fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, Stop> {
            Err(Stop("not a struct".into()))
        }
        fn serialize_struct_variant(
            self,
            _: &'static str,
            _: u32,
            _: &'static str,
            _: usize,
        ) -> Result<Self::SerializeStructVariant, Stop> {
            Err(Stop("not a struct".into()))
        }
    }
}

fn check_fields<T: RosMessage + Default>() {
    let (package, name) = T::TYPE_NAME.split_once("/msg/").unwrap();
    assert_eq!(
        field_order::of(&T::default()),
        msg_field_names(&format!("{package}/{name}")),
        "fields of {}",
        T::TYPE_NAME
    );
}

#[test]
fn rust_fields_are_in_msg_order() {
    check_fields::<builtin_interfaces::Time>();
    check_fields::<builtin_interfaces::Duration>();
    check_fields::<std_msgs::Header>();
    check_fields::<std_msgs::String>();
    check_fields::<sensor_msgs::Image>();
    check_fields::<geometry_msgs::Vector3>();
    check_fields::<geometry_msgs::Twist>();
    check_fields::<geometry_msgs::Point>();
    check_fields::<geometry_msgs::Quaternion>();
    check_fields::<geometry_msgs::Pose>();
    check_fields::<geometry_msgs::PoseStamped>();
    check_fields::<NavAction>();
    check_fields::<NavStatus>();
    check_fields::<AudioClip>();
    check_fields::<EpisodeInfo>();
    check_fields::<EpisodeResult>();
}
