//! `spinrig recover`: rewrites a recording whose writer died (no summary, a torn last chunk)
//! into a valid indexed MCAP file with every complete chunk, reading and writing as a stream.

use crate::source::mcap::{McapReadError, McapReader};
use mcap::records::Record;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum RecoverError {
    #[error(transparent)]
    Read(#[from] McapReadError),
    #[error(
        "{file}: cannot write the recovered recording: {}",
        crate::fault::mcap_message(source)
    )]
    Write {
        file: PathBuf,
        source: mcap::McapError,
    },
    #[error("{file}: refusing to overwrite the input")]
    SameFile { file: PathBuf },
    /// Not one record could be read: the input is no MCAP recording (nothing is written).
    #[error("not an MCAP recording, nothing to recover: {message}")]
    NotRecording { file: PathBuf, message: String },
}

/// What a recovery kept and what it found.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RecoverReport {
    pub messages: u64,
    pub metadata: u64,
    pub attachments: u64,
    pub first_log_time_ns: Option<u64>,
    pub last_log_time_ns: Option<u64>,
    /// The input already ended with its summary (nothing was lost).
    pub input_complete: bool,
    /// Where the input's damage starts, when it had some.
    pub damage: Option<String>,
    /// Chunks skipped whole because they were damaged (the chunks after them were kept).
    pub damaged_chunks: Vec<crate::source::mcap::ChunkDamage>,
    /// Messages dropped because their channel was defined in a damaged chunk.
    pub orphan_messages: u64,
}

pub fn recover(input: &Path, output: &Path) -> Result<RecoverReport, RecoverError> {
    if crate::output::same_file(input, output) {
        return Err(RecoverError::SameFile {
            file: output.to_path_buf(),
        });
    }
    let mut reader = McapReader::open(input)?;
    let werr = |source: mcap::McapError| RecoverError::Write {
        file: output.to_path_buf(),
        source,
    };
    // the output takes the place of `output` only once it is whole
    let staged = crate::output::Staged::new(output);
    let file = File::create(staged.partial()).map_err(|e| werr(mcap::McapError::Io(e)))?;
    let mut writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_level(crate::record::ZSTD_LEVEL as u32)
        .profile("spinrig")
        .library(format!("spinrig {} (recover)", env!("CARGO_PKG_VERSION")))
        .create(BufWriter::with_capacity(1 << 20, file))
        .map_err(werr)?;
    let mut report = RecoverReport {
        messages: 0,
        metadata: 0,
        attachments: 0,
        first_log_time_ns: None,
        last_log_time_ns: None,
        input_complete: false,
        damage: None,
        damaged_chunks: Vec::new(),
        orphan_messages: 0,
    };
    let mut schemas_in_output = std::collections::HashSet::new();
    let mut channels_in_output = std::collections::HashSet::new();
    let mut records = 0u64;
    while let Some(record) = reader.next_record() {
        let record = match record {
            Ok(r) => r,
            Err(e) if records == 0 => {
                return Err(RecoverError::NotRecording {
                    file: input.to_path_buf(),
                    message: e.to_string(),
                });
            }
            Err(e) => {
                report.damage = Some(e.to_string());
                break;
            }
        };
        records += 1;
        let w = werr;
        match record {
            Record::Schema { header, data } => {
                writer
                    .add_schema_with_id(header.id, &header.name, &header.encoding, &data)
                    .map_err(w)?;
                schemas_in_output.insert(header.id);
            }
            Record::Channel(c) => {
                let schema_id = if c.schema_id == 0 || schemas_in_output.contains(&c.schema_id) {
                    c.schema_id
                } else {
                    0
                };
                writer
                    .add_channel_with_id(
                        c.id,
                        schema_id,
                        &c.topic,
                        &c.message_encoding,
                        &c.metadata,
                    )
                    .map_err(w)?;
                channels_in_output.insert(c.id);
            }
            Record::Message { header, .. } if !channels_in_output.contains(&header.channel_id) => {
                report.orphan_messages += 1;
            }
            Record::Message { header, data } => {
                writer.write_to_known_channel(&header, &data).map_err(w)?;
                report.messages += 1;
                report.first_log_time_ns.get_or_insert(header.log_time);
                report.last_log_time_ns = Some(header.log_time);
            }
            Record::Metadata(m) => {
                writer.write_metadata(&m).map_err(w)?;
                report.metadata += 1;
            }
            Record::Attachment { header, data, .. } => {
                writer
                    .attach(&mcap::Attachment {
                        log_time: header.log_time,
                        create_time: header.create_time,
                        name: header.name,
                        media_type: header.media_type,
                        data,
                    })
                    .map_err(w)?;
                report.attachments += 1;
            }
            _ => {}
        }
    }
    report.damaged_chunks = reader.stats().damaged_chunks.clone();
    report.input_complete =
        reader.stats().complete && report.damage.is_none() && report.damaged_chunks.is_empty();
    writer.finish().map_err(werr)?;
    writer
        .into_inner()
        .flush()
        .map_err(|e| werr(mcap::McapError::Io(e)))?;
    staged.commit().map_err(|e| werr(mcap::McapError::Io(e)))?;
    Ok(report)
}
