//! MCAP files with the `mcap` crate: the channels of [`super::topics`] on each, LZ4 chunks,
//! and (for a session) a new file when one grows past its size or its time.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;

use super::RecordError;
use super::topics::{ChannelSpec, TOPICS, Topic};

/// Where the files go.
#[derive(Debug, Clone)]
pub enum Target {
    /// One file (`dragteach sim --mcap`): no rotation.
    File(PathBuf),
    /// Files `PREFIX-000.mcap`, `PREFIX-001.mcap`, … in a folder, each ended when it passes
    /// `max_bytes` or `max_s` seconds of bridge time.
    Rotating {
        /// The folder.
        dir: PathBuf,
        /// The session's name (its start), the start of every file's name.
        prefix: String,
        /// A file that reaches this size is ended.
        max_bytes: u64,
        /// A file that covers this long is ended, s.
        max_s: f64,
    },
}

/// Chunks of this size: a file cut short by a kill loses at most the chunk being filled
/// (a second or so of the session at 1 kHz) and everything before it reads back.
const CHUNK_BYTES: u64 = 256 * 1024;

struct Open {
    writer: mcap::Writer<BufWriter<File>>,
    path: PathBuf,
    channel_ids: Vec<u16>,
    sequences: Vec<u32>,
    started_s: f64,
}

/// The MCAP files of a session or a simulation.
pub struct McapFiles {
    target: Target,
    specs: Vec<ChannelSpec>,
    open: Option<Open>,
    next_part: u32,
    /// Every file written so far.
    pub paths: Vec<PathBuf>,
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> RecordError + '_ {
    move |source| RecordError::Io {
        path: path.to_owned(),
        source,
    }
}

fn mcap_error(path: &Path) -> impl FnOnce(mcap::McapError) -> RecordError + '_ {
    move |e| match e {
        mcap::McapError::Io(source) => RecordError::Io {
            path: path.to_owned(),
            source,
        },
        other => RecordError::Mcap {
            path: path.to_owned(),
            why: other.to_string(),
        },
    }
}

impl McapFiles {
    /// Files at `target` with the channels `specs` (in the order of [`TOPICS`]). Nothing is
    /// created until the first message.
    pub fn new(target: Target, specs: Vec<ChannelSpec>) -> Self {
        Self {
            target,
            specs,
            open: None,
            next_part: 0,
            paths: Vec::new(),
        }
    }

    /// The file being written, if one is.
    pub fn current(&self) -> Option<&Path> {
        self.open.as_ref().map(|o| o.path.as_path())
    }

    /// Whether a message at `t_s` starts a new file (none is open, or the open one is past
    /// its size or time); `header` is then written at its start by the caller.
    pub fn needs_new_file(&self, t_s: f64) -> Result<bool, RecordError> {
        let Some(open) = &self.open else {
            return Ok(true);
        };
        match &self.target {
            Target::File(_) => Ok(false),
            Target::Rotating {
                max_bytes, max_s, ..
            } => {
                if t_s - open.started_s >= *max_s {
                    return Ok(true);
                }
                let len = open.path.metadata().map_err(io_error(&open.path))?.len();
                Ok(len >= *max_bytes)
            }
        }
    }

    /// Ends the open file (if any) and opens the next, its channels declared.
    pub fn start_file(&mut self, t_s: f64) -> Result<&Path, RecordError> {
        self.finish()?;
        let path = match &self.target {
            Target::File(p) => p.clone(),
            Target::Rotating { dir, prefix, .. } => {
                dir.join(format!("{prefix}-{:03}.mcap", self.next_part))
            }
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io_error(dir))?;
        }
        let file = File::create(&path).map_err(io_error(&path))?;
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Lz4))
            .chunk_size(Some(CHUNK_BYTES))
            .profile("")
            .library(concat!("dragteach ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(mcap_error(&path))?;
        let mut channel_ids = Vec::with_capacity(self.specs.len());
        for spec in &self.specs {
            let schema = writer
                .add_schema(&spec.schema_name, &spec.schema_encoding, &spec.schema_data)
                .map_err(mcap_error(&path))?;
            let channel = writer
                .add_channel(schema, spec.topic, &spec.message_encoding, &BTreeMap::new())
                .map_err(mcap_error(&path))?;
            channel_ids.push(channel);
        }
        self.next_part += 1;
        self.paths.push(path.clone());
        let sequences = vec![0; channel_ids.len()];
        let open = self.open.insert(Open {
            writer,
            path,
            channel_ids,
            sequences,
            started_s: t_s,
        });
        Ok(&open.path)
    }

    /// Writes one message on `topic` at `log_time_ns` to the open file.
    pub fn write(
        &mut self,
        topic: Topic,
        log_time_ns: u64,
        data: &[u8],
    ) -> Result<(), RecordError> {
        let Some(open) = &mut self.open else {
            return Err(RecordError::NotOpen);
        };
        let k = topic as usize;
        open.sequences[k] = open.sequences[k].wrapping_add(1);
        let header = MessageHeader {
            channel_id: open.channel_ids[k],
            sequence: open.sequences[k],
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        open.writer
            .write_to_known_channel(&header, data)
            .map_err(mcap_error(&open.path))
    }

    /// Pushes what is buffered to the file (not the chunk being filled).
    pub fn flush(&mut self) -> Result<(), RecordError> {
        if let Some(open) = &mut self.open {
            open.writer.flush().map_err(mcap_error(&open.path))?;
        }
        Ok(())
    }

    /// Ends the open file: its last chunk, the summary and the footer.
    pub fn finish(&mut self) -> Result<(), RecordError> {
        if let Some(mut open) = self.open.take() {
            open.writer.finish().map_err(mcap_error(&open.path))?;
            let mut inner = open.writer.into_inner();
            inner.flush().map_err(io_error(&open.path))?;
        }
        Ok(())
    }

    /// Drops the open file without ending it (after a write failed: the disk is full).
    pub fn abandon(&mut self) {
        self.open = None;
    }

    /// The topic names, for messages.
    pub fn topics() -> &'static [&'static str] {
        &TOPICS
    }
}
