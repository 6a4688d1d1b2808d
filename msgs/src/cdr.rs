//! Whole serialized messages: encapsulation header + plain CDR body, without
//! any middleware.
//!
//! A serialized ROS 2 message (what `rclpy.serialization.serialize_message`
//! returns, what a rosbag stores, what DDS carries as the payload) is
//!
//! ```text
//! 00 01 00 00   encapsulation: id CDR_LE (00 01) + 2 option bytes (00 00)
//! body…         plain CDR (XCDR version 1), little endian
//! ```
//!
//! Body rules (OMG CDR, as rmw_fastrtps / Fast CDR apply them for ROS types,
//! checked byte for byte against rclpy by the golden test):
//! * every primitive is aligned to its own size (`u8` 1, `i32`/`u32` 4,
//!   `f64` 8), measured from the start of the *body* (the 4-byte header does
//!   not count), with zero padding;
//! * nested structs add no alignment or padding of their own;
//! * a string is a `u32` byte count *including* the terminating NUL, the UTF-8
//!   bytes, then the NUL;
//! * a sequence (`T[]`) is a `u32` element count then the elements; a fixed
//!   array (`T[N]`) is the N elements with no count.
//!
//! What rclpy's output has in addition, and why [`from_cdr`] tolerates it:
//! * it is often *longer* than the data: rmw_fastrtps sizes the buffer with
//!   its size estimate, which counts the 8-byte alignment before the elements
//!   of a `float64[]` even when the sequence is empty (0 or 4 bytes each), and
//!   the buffer keeps that length: an empty `JointState` is 36 bytes of data
//!   in a 44-byte buffer. The extra bytes at the end are not data.
//! * it is not padded to a multiple of 4 (a default `Header` is 17 bytes),
//!   and the option bytes of the header stay `00 00`.
//! * padding bytes (inside and at the end) are not initialised by rmw: they
//!   contain whatever the allocator left there. Ours are zeros.

use byteorder::{BigEndian, LittleEndian};
use serde::Serialize;
use serde::de::DeserializeOwned;

/// Length of the encapsulation header in front of the CDR body.
pub const ENCAPSULATION_HEADER_LEN: usize = 4;
/// Encapsulation id of plain CDR, big endian.
pub const CDR_BE: [u8; 2] = [0x00, 0x00];
/// Encapsulation id of plain CDR, little endian (what ROS 2 on x86/ARM
/// sends).
pub const CDR_LE: [u8; 2] = [0x00, 0x01];

/// Why a message could not be encoded or decoded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CdrError {
    /// The input cannot even hold the encapsulation header.
    #[error("serialized message is {len} bytes, shorter than the 4-byte encapsulation header")]
    MissingHeader {
        /// Length of the input.
        len: usize,
    },
    /// The encapsulation is not plain CDR (e.g. XCDR2 `00 07`, or parameter
    /// lists).
    #[error(
        "unsupported encapsulation id {id:02x?}: only plain CDR big endian [00, 00] and little endian [00, 01] are supported"
    )]
    UnsupportedEncapsulation {
        /// The two id bytes found.
        id: [u8; 2],
    },
    /// Serde/CDR refused the value (cannot happen for this crate's types).
    #[error("cannot serialize {type_name} to CDR: {source}")]
    Serialize {
        /// Rust type being serialized.
        type_name: &'static str,
        /// What cdr-encoding reported.
        #[source]
        source: cdr_encoding::Error,
    },
    /// The body does not decode as the requested type: truncated, a length
    /// field beyond the end, invalid UTF-8 in a string, or simply another
    /// type.
    #[error("cannot deserialize {type_name} from a {body_len}-byte CDR body: {source}")]
    Deserialize {
        /// Rust type requested.
        type_name: &'static str,
        /// Length of the body (input minus header).
        body_len: usize,
        /// What cdr-encoding reported.
        #[source]
        source: cdr_encoding::Error,
    },
}

fn serialize_error<T: ?Sized>(source: cdr_encoding::Error) -> CdrError {
    CdrError::Serialize {
        type_name: std::any::type_name::<T>(),
        source,
    }
}

/// Serializes `msg` as rclpy's `serialize_message` does: header `00 01 00 00`
/// then the little-endian CDR body, padding zeroed, no trailing slack.
pub fn to_cdr_le<T: Serialize>(msg: &T) -> Result<Vec<u8>, CdrError> {
    let mut out = Vec::with_capacity(64);
    out.extend_from_slice(&CDR_LE);
    out.extend_from_slice(&[0, 0]);
    cdr_encoding::to_writer::<T, LittleEndian, _>(&mut out, msg).map_err(serialize_error::<T>)?;
    Ok(out)
}

/// Serializes `msg` with header `00 00 00 00` and a big-endian body (for
/// tests of big-endian peers; ROS 2 nodes send little endian).
pub fn to_cdr_be<T: Serialize>(msg: &T) -> Result<Vec<u8>, CdrError> {
    let mut out = Vec::with_capacity(64);
    out.extend_from_slice(&CDR_BE);
    out.extend_from_slice(&[0, 0]);
    cdr_encoding::to_writer::<T, BigEndian, _>(&mut out, msg).map_err(serialize_error::<T>)?;
    Ok(out)
}

/// Deserializes a whole serialized message, little or big endian according
/// to its encapsulation header.
///
/// The two option bytes of the header are ignored, and so are bytes after
/// the decoded value: rclpy's buffers carry up to several bytes of slack
/// there (see the module docs).
pub fn from_cdr<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, CdrError> {
    let Some((header, body)) = bytes.split_first_chunk::<ENCAPSULATION_HEADER_LEN>() else {
        return Err(CdrError::MissingHeader { len: bytes.len() });
    };
    let id = [header[0], header[1]];
    let decoded = match id {
        CDR_LE => cdr_encoding::from_bytes::<T, LittleEndian>(body),
        CDR_BE => cdr_encoding::from_bytes::<T, BigEndian>(body),
        _ => return Err(CdrError::UnsupportedEncapsulation { id }),
    };
    decoded
        .map(|(value, _consumed)| value)
        .map_err(|source| CdrError::Deserialize {
            type_name: std::any::type_name::<T>(),
            body_len: body.len(),
            source,
        })
}
