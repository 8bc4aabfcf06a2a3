//! One framed log record: `length: u32 LE`, `crc32c(payload): u32 LE`, then the payload.
//! A reader tells a clean end of file from a record cut short (a torn write) and from one
//! whose bytes changed (its checksum), and never trusts a length it has not bounded.

use std::io;

/// Bytes before each payload: its length and its CRC-32C.
pub const HEADER_BYTES: u64 = 8;
/// The largest payload a record may carry, bytes: above any ingest item the server takes,
/// far below what would exhaust memory on a damaged length.
pub const MAX_PAYLOAD_BYTES: u32 = 64 << 20;

/// Appends `payload` as one record to `out`.
///
/// # Panics
/// If the payload is over [`MAX_PAYLOAD_BYTES`]: callers bound what they log.
pub fn encode(payload: &[u8], out: &mut Vec<u8>) {
    let length = u32::try_from(payload.len())
        .ok()
        .filter(|&n| n <= MAX_PAYLOAD_BYTES)
        .expect("log payloads are bounded by the ingest item limit");
    out.extend_from_slice(&length.to_le_bytes());
    out.extend_from_slice(&crc32c::crc32c(payload).to_le_bytes());
    out.extend_from_slice(payload);
}

/// What is wrong with a damaged record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Damage {
    /// The file ends inside the record (a write that did not finish).
    Torn,
    /// The payload does not match its checksum.
    Checksum,
    /// The length is larger than any record the log writes.
    Length(u32),
}

impl std::fmt::Display for Damage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Damage::Torn => f.write_str("the record is cut short"),
            Damage::Checksum => f.write_str("the record's checksum does not match"),
            Damage::Length(n) => write!(
                f,
                "the record claims {n} bytes, over the {MAX_PAYLOAD_BYTES}-byte limit"
            ),
        }
    }
}

/// One step of reading a log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Next {
    /// A whole, intact record's payload.
    Record(Vec<u8>),
    /// The input ended cleanly between records.
    End,
    /// The record starting here is damaged; nothing after it can be trusted.
    Damaged(Damage),
}

/// Reads the next record of `input`.
pub fn read(input: &mut impl io::Read) -> io::Result<Next> {
    let mut header = [0u8; HEADER_BYTES as usize];
    match read_full(input, &mut header)? {
        0 => return Ok(Next::End),
        n if n < header.len() => return Ok(Next::Damaged(Damage::Torn)),
        _ => {}
    }
    let length = u32::from_le_bytes(header[..4].try_into().expect("4 bytes"));
    let checksum = u32::from_le_bytes(header[4..].try_into().expect("4 bytes"));
    if length > MAX_PAYLOAD_BYTES {
        return Ok(Next::Damaged(Damage::Length(length)));
    }
    let mut payload = vec![0u8; length as usize];
    if read_full(input, &mut payload)? < payload.len() {
        return Ok(Next::Damaged(Damage::Torn));
    }
    if crc32c::crc32c(&payload) != checksum {
        return Ok(Next::Damaged(Damage::Checksum));
    }
    Ok(Next::Record(payload))
}

/// Fills `buf` as far as the input goes; the count read.
fn read_full(input: &mut impl io::Read, buf: &mut [u8]) -> io::Result<usize> {
    let mut filled = 0;
    while filled < buf.len() {
        match input.read(&mut buf[filled..]) {
            Ok(0) => break,
            Ok(n) => filled += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(filled)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn records(payloads: &[&[u8]]) -> Vec<u8> {
        let mut out = Vec::new();
        for p in payloads {
            encode(p, &mut out);
        }
        out
    }

    fn read_all(mut bytes: &[u8]) -> (Vec<Vec<u8>>, Next) {
        let mut out = Vec::new();
        loop {
            match read(&mut bytes).unwrap() {
                Next::Record(p) => out.push(p),
                last => return (out, last),
            }
        }
    }

    #[test]
    fn records_read_back_and_every_cut_or_flipped_byte_is_caught() {
        let bytes = records(&[b"first", b"", b"third record"]);
        let (got, last) = read_all(&bytes);
        assert_eq!(got, [b"first".to_vec(), Vec::new(), b"third record".to_vec()]);
        assert_eq!(last, Next::End);
        // Cut anywhere inside the last record: the first two survive, the third is torn.
        let third = (2 * HEADER_BYTES + 5) as usize;
        for cut in third + 1..bytes.len() {
            let (got, last) = read_all(&bytes[..cut]);
            assert_eq!(got.len(), 2, "cut at {cut}");
            assert_eq!(last, Next::Damaged(Damage::Torn), "cut at {cut}");
        }
        // Any flipped payload or checksum byte of the first record is caught there.
        for i in 4..(HEADER_BYTES + 5) as usize {
            let mut damaged = bytes.clone();
            damaged[i] ^= 0x40;
            let (got, last) = read_all(&damaged);
            assert!(got.is_empty(), "flip at {i}");
            assert_eq!(last, Next::Damaged(Damage::Checksum), "flip at {i}");
        }
        // A length no record has is refused before anything is allocated.
        let mut huge = bytes.clone();
        huge[3] = 0xff;
        assert!(matches!(read_all(&huge).1, Next::Damaged(Damage::Length(_))));
    }
}
