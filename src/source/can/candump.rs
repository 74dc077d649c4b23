//! The candump `-l` text log: its lines parsed into frames and written from them, and a reader
//! of a log file as frames, its errors naming the file and the line.

use super::*;

#[derive(Debug, thiserror::Error)]
pub enum CandumpError {
    #[error("{file}: cannot read: {source}")]
    Read {
        file: PathBuf,
        source: std::io::Error,
    },
    #[error("{file}:{line}: not a candump -l line ({message}): '{text}'")]
    Malformed {
        file: PathBuf,
        line: u64,
        message: String,
        text: String,
    },
    #[error(
        "{file}: rig '{rig}' defines no CAN layout for any channel (channels[].can): the log cannot be decoded"
    )]
    NoLayout { file: PathBuf, rig: String },
}

/// Parses one `candump -l` line: `(1436509052.249713) can0 123#DEADBEEF` (classic),
/// `... 12345678#...` (extended), `... 123##1DEADBEEF` (FD, flags nibble then data).
/// Remote frames (`#R`) and error frames give `Ok(None)`.
pub fn parse_candump_line(line: &str) -> Result<Option<CanFrame>, String> {
    let mut parts = line.split_whitespace();
    let stamp = parts.next().ok_or("empty line")?;
    let _iface = parts.next().ok_or("no interface")?;
    let frame = parts.next().ok_or("no frame")?;
    let stamp = stamp
        .strip_prefix('(')
        .and_then(|s| s.strip_suffix(')'))
        .ok_or("the timestamp is not in parentheses")?;
    let (sec, frac) = stamp
        .split_once('.')
        .ok_or("the timestamp has no fraction")?;
    let sec: u64 = sec.parse().map_err(|_| "bad timestamp seconds")?;
    if frac.is_empty() || frac.len() > 9 || !frac.bytes().all(|b| b.is_ascii_digit()) {
        return Err("bad timestamp fraction".into());
    }
    let frac_ns: u64 = format!("{frac:0<9}")
        .parse()
        .map_err(|_| "bad timestamp fraction")?;
    let t_ns = sec
        .checked_mul(1_000_000_000)
        .and_then(|s| s.checked_add(frac_ns))
        .ok_or("timestamp out of range")?;
    let (id_text, rest) = frame.split_once('#').ok_or("no '#' in the frame")?;
    if id_text.is_empty() || id_text.len() > 8 {
        return Err(format!("bad CAN ID '{id_text}'"));
    }
    let id = u32::from_str_radix(id_text, 16).map_err(|_| format!("bad CAN ID '{id_text}'"))?;
    let extended = id_text.len() == 8;
    if extended && id & 0x2000_0000 != 0 {
        return Ok(None); // error frame
    }
    if id > 0x1FFF_FFFF || (!extended && id > 0x7FF) {
        return Err(format!("CAN ID '{id_text}' out of range"));
    }
    let (fd, hex) = match rest.strip_prefix('#') {
        Some(r) => {
            let mut chars = r.chars();
            let flags = chars.next().ok_or("FD frame without flags")?;
            if !flags.is_ascii_hexdigit() {
                return Err("bad FD flags".into());
            }
            (true, chars.as_str())
        }
        None if rest.starts_with('R') => return Ok(None),
        None => (false, rest),
    };
    if !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
        // also keeps the two-digit slices below on character boundaries
        return Err("bad hex data".into());
    }
    if hex.len() % 2 != 0 {
        return Err("odd number of hex digits".into());
    }
    let data = (0..hex.len() / 2)
        .map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16))
        .collect::<Result<Vec<u8>, _>>()
        .map_err(|_| "bad hex data")?;
    if data.len() > if fd { 64 } else { 8 } {
        return Err(format!("{} data bytes is too many", data.len()));
    }
    Ok(Some(CanFrame {
        t_ns,
        id,
        extended,
        fd,
        data,
    }))
}

/// One `candump -l` line for `frame` on `interface` (no newline).
pub fn format_candump_line(frame: &CanFrame, interface: &str) -> String {
    let id = if frame.extended {
        format!("{:08X}", frame.id)
    } else {
        format!("{:03X}", frame.id)
    };
    let sep = if frame.fd { "##0" } else { "#" };
    let mut hex = String::with_capacity(2 * frame.data.len());
    for b in &frame.data {
        hex.push_str(&format!("{b:02X}"));
    }
    format!(
        "({}.{:06}) {interface} {id}{sep}{hex}",
        frame.t_ns / 1_000_000_000,
        (frame.t_ns % 1_000_000_000) / 1000
    )
}

/// Streams frames from a candump log, line by line.
pub struct CandumpReader<R> {
    file: PathBuf,
    lines: std::io::Lines<R>,
    line: u64,
    done: bool,
}

impl CandumpReader<std::io::BufReader<std::fs::File>> {
    pub fn open(path: &Path) -> Result<Self, CandumpError> {
        let f = std::fs::File::open(path).map_err(|source| CandumpError::Read {
            file: path.to_path_buf(),
            source,
        })?;
        Ok(Self::new(std::io::BufReader::new(f), path))
    }
}

impl<R: BufRead> CandumpReader<R> {
    pub fn new(reader: R, name: &Path) -> Self {
        Self {
            file: name.to_path_buf(),
            lines: reader.lines(),
            line: 0,
            done: false,
        }
    }
}

impl<R: BufRead> Iterator for CandumpReader<R> {
    type Item = Result<CanFrame, CandumpError>;
    fn next(&mut self) -> Option<Self::Item> {
        while !self.done {
            let text = match self.lines.next()? {
                Ok(t) => t,
                Err(source) => {
                    self.done = true;
                    return Some(Err(CandumpError::Read {
                        file: self.file.clone(),
                        source,
                    }));
                }
            };
            self.line += 1;
            if text.trim().is_empty() {
                continue;
            }
            match parse_candump_line(&text) {
                Ok(Some(f)) => return Some(Ok(f)),
                Ok(None) => continue,
                Err(message) => {
                    self.done = true;
                    let mut text = text;
                    // at a character boundary (found by the fuzzer)
                    let mut cut = text.len().min(120);
                    while !text.is_char_boundary(cut) {
                        cut -= 1;
                    }
                    text.truncate(cut);
                    return Some(Err(CandumpError::Malformed {
                        file: self.file.clone(),
                        line: self.line,
                        message,
                        text,
                    }));
                }
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_with_non_ascii_data_is_an_error_not_a_panic() {
        // found by the fuzzer (`tests/fuzz.rs`): slicing the hex at a multibyte character
        for line in [
            "(1767225600.000585) can0 201##00036é4015406",
            "(1767225600.000585) can0 201#0é",
            "(1767225600.000585) can0 201#0G",
        ] {
            assert!(parse_candump_line(line).is_err(), "{line}");
        }
        let long = format!("(1767225600.000585) can0 201#{}", "é".repeat(100));
        let mut reader = CandumpReader::new(std::io::Cursor::new(long), Path::new("x.log"));
        assert!(matches!(
            reader.next(),
            Some(Err(CandumpError::Malformed { .. }))
        ));
        let ok = parse_candump_line("(1767225600.000585) can0 201#DEADBEEF").unwrap();
        assert_eq!(ok.map(|f| f.data), Some(vec![0xDE, 0xAD, 0xBE, 0xEF]));
    }
}
