//! CDR as ROS 2 puts it on the wire and rosbag2 stores it: a 4-byte encapsulation header
//! (`00 01 00 00` = plain CDR, little endian) followed by the serde-CDR payload.

use byteorder::{BigEndian, LittleEndian};
use serde::{de::DeserializeOwned, Serialize};

/// Encapsulation header of little-endian plain CDR, the form every ROS 2 RMW publishes.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Serializes `value` as little-endian CDR with its encapsulation header.
pub fn encode_cdr<T: Serialize>(value: &T) -> Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity(64);
    out.extend_from_slice(&CDR_LE_HEADER);
    // Alignment in CDR counts from the end of the encapsulation header, which the serializer
    // does: it aligns on the bytes it wrote itself.
    cdr_encoding::to_writer::<T, LittleEndian, _>(&mut out, value).map_err(|e| e.to_string())?;
    Ok(out)
}

/// Deserializes CDR bytes that start with an encapsulation header (either byte order).
pub fn decode_cdr<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, String> {
    if bytes.len() < 4 {
        return Err(format!(
            "{} bytes is shorter than the 4-byte CDR encapsulation header",
            bytes.len()
        ));
    }
    let payload = &bytes[4..];
    let value = match (bytes[0], bytes[1]) {
        (0x00, 0x01) => cdr_encoding::from_bytes::<T, LittleEndian>(payload),
        (0x00, 0x00) => cdr_encoding::from_bytes::<T, BigEndian>(payload),
        (a, b) => {
            return Err(format!(
                "unsupported CDR encapsulation {a:02x} {b:02x} (expected plain CDR 00 00 or 00 01)"
            ))
        }
    };
    value.map(|(v, _)| v).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Serialize, serde::Deserialize, PartialEq, Debug)]
    struct Sample {
        a: u8,
        b: f64,
        s: String,
    }

    #[test]
    fn header_then_aligned_payload() {
        let bytes = encode_cdr(&Sample {
            a: 7,
            b: 1.5,
            s: "hi".into(),
        })
        .unwrap();
        assert_eq!(&bytes[..4], &CDR_LE_HEADER);
        // u8 at payload 0, f64 aligned to payload offset 8.
        assert_eq!(bytes[4], 7);
        assert_eq!(&bytes[12..20], &1.5f64.to_le_bytes());
        let back: Sample = decode_cdr(&bytes).unwrap();
        assert_eq!(
            back,
            Sample {
                a: 7,
                b: 1.5,
                s: "hi".into()
            }
        );
    }

    #[test]
    fn rejects_short_and_unknown_encapsulation() {
        assert!(decode_cdr::<Sample>(&[0, 1])
            .unwrap_err()
            .contains("shorter"));
        assert!(decode_cdr::<Sample>(&[0, 9, 0, 0, 1])
            .unwrap_err()
            .contains("unsupported"));
    }
}
