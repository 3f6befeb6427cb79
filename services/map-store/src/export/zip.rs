//! A streaming zip writer (APPNOTE 6.3.x): entries stored (method 0, no
//! compression), each written whole with its CRC-32 known up front, so no
//! seeking and no data descriptors. Zip64 end records are added when there
//! are 65535 entries or more; an entry that would start beyond 4 GiB is
//! refused. Only the central directory (names, CRCs, sizes, offsets) is
//! kept in memory.

use super::{Closed, Sink};

/// One written entry, for the central directory.
struct Entry {
    name: String,
    crc: u32,
    size: u32,
    offset: u32,
}

/// The zip being written into a [`Sink`].
pub(crate) struct ZipWriter {
    entries: Vec<Entry>,
    start: u64,
}

/// An entry is too large or starts too far for a zip without zip64 sizes.
#[derive(Debug)]
pub(crate) enum ZipError {
    Closed,
    TooLarge,
}

impl From<Closed> for ZipError {
    fn from(_: Closed) -> Self {
        ZipError::Closed
    }
}

/// MS-DOS date of 1980-01-01: exports are byte-identical for the same data.
const DOS_DATE: u16 = (1 << 5) | 1;
/// UTF-8 names (general purpose bit 11).
const UTF8: u16 = 1 << 11;

impl ZipWriter {
    pub(crate) fn new(sink: &Sink) -> ZipWriter {
        ZipWriter { entries: Vec::new(), start: sink.written }
    }

    /// Writes entry `name` with `data`.
    pub(crate) async fn entry(&mut self, sink: &mut Sink, name: &str, data: &[u8]) -> Result<(), ZipError> {
        let offset = u32::try_from(sink.written - self.start).map_err(|_| ZipError::TooLarge)?;
        let size = u32::try_from(data.len()).map_err(|_| ZipError::TooLarge)?;
        let crc = crc32fast::hash(data);
        let mut h = Vec::with_capacity(30 + name.len());
        h.extend_from_slice(&0x0403_4b50u32.to_le_bytes());
        h.extend_from_slice(&20u16.to_le_bytes()); // version needed
        h.extend_from_slice(&UTF8.to_le_bytes());
        h.extend_from_slice(&0u16.to_le_bytes()); // stored
        h.extend_from_slice(&0u16.to_le_bytes()); // time
        h.extend_from_slice(&DOS_DATE.to_le_bytes());
        h.extend_from_slice(&crc.to_le_bytes());
        h.extend_from_slice(&size.to_le_bytes());
        h.extend_from_slice(&size.to_le_bytes());
        h.extend_from_slice(&u16::try_from(name.len()).map_err(|_| ZipError::TooLarge)?.to_le_bytes());
        h.extend_from_slice(&0u16.to_le_bytes()); // extra
        h.extend_from_slice(name.as_bytes());
        sink.write(&h).await?;
        sink.write(data).await?;
        self.entries.push(Entry { name: name.to_string(), crc, size, offset });
        Ok(())
    }

    /// Writes the central directory and the end records.
    pub(crate) async fn finish(self, sink: &mut Sink) -> Result<(), ZipError> {
        let cd_start = sink.written - self.start;
        let mut cd = Vec::new();
        for e in &self.entries {
            cd.extend_from_slice(&0x0201_4b50u32.to_le_bytes());
            cd.extend_from_slice(&(0x0300u16 | 45).to_le_bytes()); // made by: Unix, 4.5
            cd.extend_from_slice(&20u16.to_le_bytes());
            cd.extend_from_slice(&UTF8.to_le_bytes());
            cd.extend_from_slice(&0u16.to_le_bytes());
            cd.extend_from_slice(&0u16.to_le_bytes());
            cd.extend_from_slice(&DOS_DATE.to_le_bytes());
            cd.extend_from_slice(&e.crc.to_le_bytes());
            cd.extend_from_slice(&e.size.to_le_bytes());
            cd.extend_from_slice(&e.size.to_le_bytes());
            cd.extend_from_slice(&(e.name.len() as u16).to_le_bytes());
            cd.extend_from_slice(&[0; 8]); // extra, comment, disk, internal attributes
            cd.extend_from_slice(&(0o100644u32 << 16).to_le_bytes()); // external: regular file 0644
            cd.extend_from_slice(&e.offset.to_le_bytes());
            cd.extend_from_slice(e.name.as_bytes());
            if cd.len() >= 64 * 1024 {
                sink.write(&cd).await?;
                cd.clear();
            }
        }
        sink.write(&cd).await?;
        let cd_size = sink.written - self.start - cd_start;
        let n = self.entries.len() as u64;
        let mut end = Vec::new();
        let zip64 = n >= 0xFFFF || cd_start >= 0xFFFF_FFFF || cd_size >= 0xFFFF_FFFF;
        if zip64 {
            let record = sink.written - self.start;
            end.extend_from_slice(&0x0606_4b50u32.to_le_bytes());
            end.extend_from_slice(&44u64.to_le_bytes());
            end.extend_from_slice(&45u16.to_le_bytes());
            end.extend_from_slice(&45u16.to_le_bytes());
            end.extend_from_slice(&0u32.to_le_bytes());
            end.extend_from_slice(&0u32.to_le_bytes());
            end.extend_from_slice(&n.to_le_bytes());
            end.extend_from_slice(&n.to_le_bytes());
            end.extend_from_slice(&cd_size.to_le_bytes());
            end.extend_from_slice(&cd_start.to_le_bytes());
            end.extend_from_slice(&0x0706_4b50u32.to_le_bytes());
            end.extend_from_slice(&0u32.to_le_bytes());
            end.extend_from_slice(&record.to_le_bytes());
            end.extend_from_slice(&1u32.to_le_bytes());
        }
        let n16 = if zip64 { 0xFFFF } else { n as u16 };
        let clamp = |v: u64| u32::try_from(v).unwrap_or(u32::MAX);
        end.extend_from_slice(&0x0605_4b50u32.to_le_bytes());
        end.extend_from_slice(&[0; 4]);
        end.extend_from_slice(&n16.to_le_bytes());
        end.extend_from_slice(&n16.to_le_bytes());
        end.extend_from_slice(&(if zip64 { u32::MAX } else { clamp(cd_size) }).to_le_bytes());
        end.extend_from_slice(&(if zip64 { u32::MAX } else { clamp(cd_start) }).to_le_bytes());
        end.extend_from_slice(&0u16.to_le_bytes());
        sink.write(&end).await?;
        Ok(())
    }
}
