//! CDR encoding of the message types, without rclpy.
//!
//! Invariants: `from_cdr(to_cdr_le(m)) == m` and `from_cdr(to_cdr_be(m)) == m`
//! for every golden case; the byte layout of a few messages equals what was
//! worked out by hand from the CDR rules (and matches rclpy's output with its
//! uninitialised padding zeroed); padding contents and trailing slack, which
//! rclpy leaves uninitialised, do not change what is decoded.

#[path = "../examples/golden/cases.rs"]
mod cases;

use msgs::{
    CdrError, DiagnosticStatus, Float64MultiArray, Header, JointState, KeyValue,
    PoseWithCovariance, RosMessage, Time, from_cdr, to_cdr_be, to_cdr_le,
};

#[test]
fn every_case_round_trips_little_and_big_endian() {
    for c in cases::cases() {
        let le = c.encode();
        assert_eq!(&le[..4], &[0, 1, 0, 0], "{}", c.name());
        c.check_decode(&le)
            .unwrap_or_else(|e| panic!("{} LE: {e}", c.name()));
    }
    // Big endian through a typed value (the cases encode LE only).
    let js = JointState {
        header: Header::new(Time::from_nanos(-7), "f"),
        name: vec!["a".into(), "bcd".into()],
        position: vec![1.0, -2.0],
        velocity: vec![],
        effort: vec![0.5, 0.25],
    };
    let be = to_cdr_be(&js).unwrap();
    assert_eq!(&be[..4], &[0, 0, 0, 0]);
    assert_ne!(be, to_cdr_le(&js).unwrap());
    assert_eq!(from_cdr::<JointState>(&be).unwrap(), js);
}

#[test]
fn case_names_are_unique_and_every_type_is_covered() {
    let all = cases::cases();
    let mut names: Vec<_> = all.iter().map(|c| c.name()).collect();
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), all.len(), "duplicate case name");

    macro_rules! covered {
        ($ty:ty) => {
            assert!(
                all.iter()
                    .any(|c| c.type_name() == <$ty as RosMessage>::TYPE_NAME),
                "no golden case for {}",
                <$ty as RosMessage>::TYPE_NAME
            );
        };
    }
    msgs::for_each_message!(covered);
}

/// sensor_msgs/JointState, one joint. Worked out by hand; identical to
/// rclpy 9.1.2's `serialize_message` with its uninitialised padding zeroed
/// and its 8 bytes of trailing slack cut.
#[test]
fn joint_state_layout_by_hand() {
    let js = JointState {
        header: Header::new(
            Time {
                sec: -1,
                nanosec: 5,
            },
            "a",
        ),
        name: vec!["j1".into()],
        position: vec![1.0],
        velocity: vec![],
        effort: vec![],
    };
    #[rustfmt::skip]
    let want: &[u8] = &[
        0x00, 0x01, 0x00, 0x00,             // encapsulation CDR_LE, options 0
        // body offset 0
        0xff, 0xff, 0xff, 0xff,             // header.stamp.sec = -1
        0x05, 0x00, 0x00, 0x00,             // header.stamp.nanosec = 5
        0x02, 0x00, 0x00, 0x00,             // frame_id: length 2 incl. NUL
        b'a', 0x00,                         //   "a" NUL
        0x00, 0x00,                         //   pad to 4 (offset 14 -> 16)
        0x01, 0x00, 0x00, 0x00,             // name: 1 element
        0x03, 0x00, 0x00, 0x00,             //   length 3
        b'j', b'1', 0x00,                   //   "j1" NUL
        0x00,                               //   pad to 4 (27 -> 28)
        0x01, 0x00, 0x00, 0x00,             // position: 1 element (offset 28)
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xf0, 0x3f, // 1.0 at offset 32 (8-aligned)
        0x00, 0x00, 0x00, 0x00,             // velocity: 0 elements
        0x00, 0x00, 0x00, 0x00,             // effort: 0 elements
    ];
    assert_eq!(to_cdr_le(&js).unwrap(), want);
    assert_eq!(from_cdr::<JointState>(want).unwrap(), js);
}

/// f64 alignment is relative to the body, not to the whole buffer: after a
/// `u32` count at body offset 8 come 4 padding bytes, the double at 16.
#[test]
fn float64_multi_array_layout_by_hand() {
    let m = Float64MultiArray::from_data(vec![-2.0]);
    #[rustfmt::skip]
    let want: &[u8] = &[
        0x00, 0x01, 0x00, 0x00,
        0x00, 0x00, 0x00, 0x00,             // layout.dim: 0 elements
        0x00, 0x00, 0x00, 0x00,             // layout.data_offset = 0
        0x01, 0x00, 0x00, 0x00,             // data: 1 element (offset 8)
        0x00, 0x00, 0x00, 0x00,             // pad to 8 (12 -> 16)
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xc0, // -2.0
    ];
    assert_eq!(to_cdr_le(&m).unwrap(), want);
}

/// `byte level` is one octet; the following string count is 4-aligned.
#[test]
fn diagnostic_status_layout_by_hand() {
    let s = DiagnosticStatus {
        level: DiagnosticStatus::STALE,
        name: "n".into(),
        message: String::new(),
        hardware_id: "hw".into(),
        values: vec![KeyValue::new("k", "v")],
    };
    #[rustfmt::skip]
    let want: &[u8] = &[
        0x00, 0x01, 0x00, 0x00,
        0x03,                               // level = STALE
        0x00, 0x00, 0x00,                   // pad to 4
        0x02, 0x00, 0x00, 0x00, b'n', 0x00, // name "n"
        0x00, 0x00,                         // pad
        0x01, 0x00, 0x00, 0x00, 0x00,       // message "" (length 1: just NUL)
        0x00, 0x00, 0x00,                   // pad
        0x03, 0x00, 0x00, 0x00, b'h', b'w', 0x00, // hardware_id "hw"
        0x00,                               // pad
        0x01, 0x00, 0x00, 0x00,             // values: 1 element
        0x02, 0x00, 0x00, 0x00, b'k', 0x00, 0x00, 0x00, // key "k" + pad
        0x02, 0x00, 0x00, 0x00, b'v', 0x00, // value "v"
    ];
    assert_eq!(to_cdr_le(&s).unwrap(), want);
}

/// A fixed array `float64[36]` has no length prefix: 36 × 8 bytes follow the
/// pose directly.
#[test]
fn covariance_is_a_fixed_array_without_count() {
    let m = PoseWithCovariance {
        covariance: std::array::from_fn(|i| i as f64),
        ..Default::default()
    };
    let bytes = to_cdr_le(&m).unwrap();
    assert_eq!(bytes.len(), 4 + 7 * 8 + 36 * 8);
    let cov = 4 + 7 * 8; // header + pose (7 doubles, 8-aligned from body offset 0)
    assert_eq!(&bytes[cov + 8..cov + 16], &1.0f64.to_le_bytes());
    assert_eq!(&bytes[bytes.len() - 8..], &35.0f64.to_le_bytes());
    assert_eq!(from_cdr::<PoseWithCovariance>(&bytes).unwrap(), m);
}

/// rclpy's buffers have garbage in padding and slack after the data; both
/// must be ignored.
#[test]
fn padding_contents_and_trailing_slack_are_ignored() {
    let js = JointState {
        header: Header::new(
            Time {
                sec: -1,
                nanosec: 5,
            },
            "a",
        ),
        name: vec!["j1".into()],
        position: vec![1.0],
        velocity: vec![],
        effort: vec![],
    };
    let mut bytes = to_cdr_le(&js).unwrap();
    // Padding positions from joint_state_layout_by_hand (whole-buffer offsets).
    for i in [18, 19, 31] {
        assert_eq!(bytes[i], 0);
        bytes[i] = 0xa5;
    }
    bytes.extend_from_slice(&[0x7f; 8]);
    assert_eq!(from_cdr::<JointState>(&bytes).unwrap(), js);
}

#[test]
fn errors_are_typed() {
    assert!(matches!(
        from_cdr::<Time>(&[0, 1, 0]),
        Err(CdrError::MissingHeader { len: 3 })
    ));
    assert!(matches!(
        from_cdr::<Time>(&[0, 7, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0]),
        Err(CdrError::UnsupportedEncapsulation { id: [0, 7] })
    ));
    let full = to_cdr_le(&Header::new(Time::ZERO, "frame")).unwrap();
    let err = from_cdr::<Header>(&full[..full.len() - 2]).unwrap_err();
    assert!(
        matches!(err, CdrError::Deserialize { body_len, .. } if body_len == full.len() - 6),
        "{err:?}"
    );
    assert!(err.to_string().contains("Header"), "{err}");
}
