//! The mutator: byte-level changes for every format, and text-aware ones
//! (numbers replaced by hostile values, deep nesting, many siblings) for text formats.

use crate::rng::Rng;

/// Numbers that break careless code: zero, signs, the edges of every integer
/// width, the float extremes, NaN and infinities, and digit strings too long for any type.
pub const INTERESTING_NUMBERS: &[&str] = &[
    "0",
    "-0",
    "1",
    "-1",
    "2",
    "3",
    "7",
    "255",
    "256",
    "-128",
    "65535",
    "65536",
    "2147483647",
    "2147483648",
    "-2147483648",
    "-2147483649",
    "4294967295",
    "4294967296",
    "9223372036854775807",
    "9223372036854775808",
    "-9223372036854775808",
    "18446744073709551615",
    "18446744073709551616",
    "1e308",
    "-1e308",
    "1e309",
    "1.7976931348623157e308",
    "3.4028235e38",
    "1e-308",
    "5e-324",
    "1e300",
    "1e9",
    "1e10",
    "1000000",
    "0.0",
    "-0.0",
    "0.5",
    "nan",
    "NaN",
    "-nan",
    "inf",
    "-inf",
    "+inf",
    "Infinity",
    ".nan",
    ".inf",
    "-.inf",
    "1e",
    "0x7fffffff",
    "99999999999999999999999999999999999999999",
];

/// A number of `n` nines (`n` of several hundred: no integer or float holds it exactly).
fn huge_digits(n: usize) -> String {
    "9".repeat(n)
}

/// Openers repeated to nest deeply (`[[[[`, `<a><a>`, YAML maps and lists).
const NESTING: &[&str] = &["[", "{", "<a>", "- ", "a: {", "[[a]]\n", "(", "a:\n ", "- [", "<a b=\"1\">"];

/// How the input is mutated.
#[derive(Debug, Clone)]
pub struct Mutator {
    rng: Rng,
    text: bool,
    max_len: usize,
    dictionary: Vec<Vec<u8>>,
}

impl Mutator {
    /// A mutator; `text` enables the text-aware mutations; `seeds` give the dictionary
    /// of words (runs of letters, digits and `_`) spliced in at random.
    #[must_use]
    pub fn new(seed: u64, text: bool, max_len: usize, seeds: &[Vec<u8>]) -> Self {
        let mut dictionary: Vec<Vec<u8>> = Vec::new();
        for s in seeds {
            for w in s.split(|b| !(b.is_ascii_alphanumeric() || *b == b'_' || *b == b'-')) {
                if w.len() >= 2 && w.len() <= 32 && !dictionary.iter().any(|d| d == w) && dictionary.len() < 4096 {
                    dictionary.push(w.to_vec());
                }
            }
        }
        for extra in
            ["\n", "\"", "'", "=", ":", "[", "]", "{", "}", "<", ">", "/>", "</", "#", ",", "\\", "\0", "..", "/"]
        {
            dictionary.push(extra.as_bytes().to_vec());
        }
        Mutator { rng: Rng::new(seed), text, max_len: max_len.max(16), dictionary }
    }

    /// The generator (for callers that want more choices from the same stream).
    pub fn rng(&mut self) -> &mut Rng {
        &mut self.rng
    }

    /// A mutant of one of `seeds` (an empty input when there are none).
    pub fn mutant(&mut self, seeds: &[Vec<u8>]) -> Vec<u8> {
        let mut data = if seeds.is_empty() { Vec::new() } else { self.rng.pick(seeds).clone() };
        let rounds = if self.rng.one_in(4) { 1 + self.rng.below(8) } else { 1 + self.rng.below(2) };
        for _ in 0..rounds {
            self.once(&mut data, seeds);
            if data.len() > self.max_len {
                data.truncate(self.max_len);
            }
        }
        data
    }

    fn once(&mut self, data: &mut Vec<u8>, seeds: &[Vec<u8>]) {
        let choice = if self.text {
            // Text formats: favour the number, nesting and repetition changes.
            self.rng.below(16)
        } else {
            self.rng.below(11)
        };
        match choice {
            0 => self.bit_flip(data),
            1 => self.set_byte(data),
            2 => self.insert_bytes(data),
            3 => self.delete_range(data),
            4 => self.duplicate_range(data),
            5 => self.splice(data, seeds),
            6 => self.overwrite_int(data),
            7 => self.truncate(data),
            8 => self.insert_word(data),
            9 | 10 => self.overwrite_int(data),
            11 | 12 => self.replace_number(data),
            13 => self.nest(data),
            14 => self.repeat_line(data),
            _ => self.replace_number(data),
        }
    }

    fn pos(&mut self, data: &[u8]) -> usize {
        self.rng.below(data.len() + 1)
    }

    fn bit_flip(&mut self, data: &mut [u8]) {
        if !data.is_empty() {
            let i = self.rng.below(data.len());
            data[i] ^= 1 << self.rng.below(8);
        }
    }

    fn set_byte(&mut self, data: &mut [u8]) {
        if !data.is_empty() {
            let i = self.rng.below(data.len());
            data[i] = *self.rng.pick(&[0u8, 0xff, 0x7f, 0x80, 0x01, b'0', b'9', b'-', b'.', b'\n', b' ']);
            if self.rng.one_in(3) {
                data[i] = u8::try_from(self.rng.below(256)).unwrap_or(0);
            }
        }
    }

    fn insert_bytes(&mut self, data: &mut Vec<u8>) {
        let at = self.pos(data);
        let n = 1 + self.rng.below(16);
        let bytes: Vec<u8> = (0..n).map(|_| u8::try_from(self.rng.below(256)).unwrap_or(0)).collect();
        data.splice(at..at, bytes);
    }

    fn range(&mut self, data: &[u8]) -> (usize, usize) {
        let a = self.rng.below(data.len() + 1);
        let max = (data.len() - a).min(if self.rng.one_in(4) { data.len() } else { 64 });
        (a, a + self.rng.below(max + 1))
    }

    fn delete_range(&mut self, data: &mut Vec<u8>) {
        let (a, b) = self.range(data);
        data.drain(a..b);
    }

    fn duplicate_range(&mut self, data: &mut Vec<u8>) {
        let (a, b) = self.range(data);
        if a == b {
            return;
        }
        let chunk = data[a..b].to_vec();
        let times = *self.rng.pick(&[1usize, 1, 1, 2, 2, 10, 10, 100, 1000, 20_000]);
        let times = times.min(self.max_len.saturating_sub(data.len()) / chunk.len());
        let at = self.pos(data);
        let mut rep = Vec::with_capacity(chunk.len() * times);
        for _ in 0..times {
            rep.extend_from_slice(&chunk);
        }
        data.splice(at..at, rep);
    }

    fn splice(&mut self, data: &mut Vec<u8>, seeds: &[Vec<u8>]) {
        if seeds.is_empty() {
            return;
        }
        let other = self.rng.pick(seeds).clone();
        let cut = self.pos(data);
        let from = self.rng.below(other.len() + 1);
        data.truncate(cut);
        data.extend_from_slice(&other[from..]);
    }

    fn overwrite_int(&mut self, data: &mut [u8]) {
        if data.is_empty() {
            return;
        }
        let v: u64 = *self.rng.pick(&[
            0,
            1,
            2,
            0x7f,
            0x80,
            0xff,
            0x100,
            0x7fff,
            0x8000,
            0xffff,
            0x1_0000,
            0x7fff_ffff,
            0x8000_0000,
            0xffff_ffff,
            0x1_0000_0000,
            0x7fff_ffff_ffff_ffff,
            0x8000_0000_0000_0000,
            u64::MAX,
            12_000,
            46_341,
            65_537,
        ]);
        let width = *self.rng.pick(&[1usize, 2, 4, 4, 8]);
        let width = width.min(data.len());
        let at = self.rng.below(data.len() - width + 1);
        let bytes = if self.rng.one_in(2) { v.to_le_bytes() } else { (v << (64 - 8 * width as u32)).to_be_bytes() };
        data[at..at + width].copy_from_slice(&bytes[..width]);
    }

    fn truncate(&mut self, data: &mut Vec<u8>) {
        let at = self.pos(data);
        data.truncate(at);
    }

    fn insert_word(&mut self, data: &mut Vec<u8>) {
        let w = self.rng.pick(&self.dictionary).clone();
        let at = self.pos(data);
        data.splice(at..at, w);
    }

    /// Replaces one number (a run of digits with sign, point and exponent) by a hostile value.
    fn replace_number(&mut self, data: &mut Vec<u8>) {
        let spans = number_spans(data);
        let value = if self.rng.one_in(12) {
            huge_digits(*self.rng.pick(&[40usize, 400, 5000]))
        } else {
            (*self.rng.pick(INTERESTING_NUMBERS)).to_string()
        };
        if spans.is_empty() {
            let at = self.pos(data);
            data.splice(at..at, value.into_bytes());
            return;
        }
        let (a, b) = *self.rng.pick(&spans);
        data.splice(a..b, value.into_bytes());
    }

    /// Inserts a deep nest of one opener (and sometimes the closers).
    fn nest(&mut self, data: &mut Vec<u8>) {
        let opener = *self.rng.pick(NESTING);
        let depth = *self.rng.pick(&[3usize, 10, 10, 100, 100, 1000, 5000, 20_000, 100_000]);
        let depth = depth.min(self.max_len.saturating_sub(data.len()) / (opener.len() * 2 + 1));
        let at = self.pos(data);
        let mut s = String::new();
        for i in 0..depth {
            if opener.ends_with(' ') && self.rng.one_in(2) {
                // YAML: indent by depth, one level per line.
                s.push('\n');
                s.push_str(&" ".repeat(i.min(2000)));
            }
            s.push_str(opener);
        }
        if self.rng.one_in(2) {
            let closer = match opener {
                "[" | "- [" => "]",
                "{" | "a: {" => "}",
                "<a>" | "<a b=\"1\">" => "</a>",
                "(" => ")",
                _ => "",
            };
            s.push_str(&closer.repeat(depth));
        }
        data.splice(at..at, s.into_bytes());
    }

    /// Repeats one line many times (thousands of sibling keys or elements).
    fn repeat_line(&mut self, data: &mut Vec<u8>) {
        let starts: Vec<usize> = std::iter::once(0)
            .chain(data.iter().enumerate().filter(|(_, &b)| b == b'\n').map(|(i, _)| i + 1))
            .collect();
        let a = *self.rng.pick(&starts);
        let b = data[a..].iter().position(|&c| c == b'\n').map_or(data.len(), |p| a + p + 1);
        if a >= b {
            return;
        }
        let line = data[a..b].to_vec();
        let times = *self.rng.pick(&[2usize, 2, 3, 10, 10, 100, 1000, 10_000, 100_000]);
        let times = times.min(self.max_len.saturating_sub(data.len()) / line.len());
        let mut rep = Vec::with_capacity(line.len() * times);
        for _ in 0..times {
            rep.extend_from_slice(&line);
        }
        data.splice(b..b, rep);
    }
}

/// The byte spans of the numbers in `data`: `-?digits(.digits)?(e[+-]?digits)?`.
#[must_use]
pub fn number_spans(data: &[u8]) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut i = 0;
    while i < data.len() {
        if data[i].is_ascii_digit() {
            let start = if i > 0 && data[i - 1] == b'-' { i - 1 } else { i };
            let mut j = i;
            while j < data.len() && (data[j].is_ascii_digit() || matches!(data[j], b'.' | b'e' | b'E' | b'_')) {
                if matches!(data[j], b'e' | b'E') && j + 1 < data.len() && matches!(data[j + 1], b'+' | b'-') {
                    j += 1;
                }
                j += 1;
            }
            spans.push((start, j));
            i = j;
        } else {
            i += 1;
        }
    }
    spans
}

/// The CRC-32 (IEEE) of `bytes`, as PNG chunks carry it.
#[must_use]
pub fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = 0xffff_ffffu32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 == 1 { (crc >> 1) ^ 0xedb8_8320 } else { crc >> 1 };
        }
    }
    !crc
}

/// Rewrites the CRC of every whole chunk of a PNG, so a mutated header reaches
/// the decoder's checks of the values instead of failing the checksum.
pub fn fix_png_crcs(data: &mut [u8]) {
    const SIG: &[u8] = b"\x89PNG\r\n\x1a\n";
    if !data.starts_with(SIG) {
        return;
    }
    let mut at = SIG.len();
    while at + 12 <= data.len() {
        let len = u32::from_be_bytes([data[at], data[at + 1], data[at + 2], data[at + 3]]) as usize;
        let Some(end) = at.checked_add(8).and_then(|x| x.checked_add(len)) else { return };
        if end + 4 > data.len() {
            return;
        }
        let crc = crc32(&data[at + 4..end]);
        data[end..end + 4].copy_from_slice(&crc.to_be_bytes());
        at = end + 4;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_found_with_sign_and_exponent() {
        let s = b"a = -12.5e+3, b = 7\nc = x9";
        let spans: Vec<&[u8]> = number_spans(s).iter().map(|&(a, b)| &s[a..b]).collect();
        assert_eq!(spans, vec![&b"-12.5e+3"[..], b"7", b"9"]);
    }

    #[test]
    fn crc_matches_the_png_reference() {
        // The CRC of an IEND chunk's type is the constant every PNG ends with.
        assert_eq!(crc32(b"IEND"), 0xae42_6082);
    }

    #[test]
    fn mutants_are_deterministic_and_bounded() {
        let seeds = vec![b"x = 1\ny = [2, 3]\n".to_vec()];
        let run = |seed| {
            let mut m = Mutator::new(seed, true, 4096, &seeds);
            (0..200).map(|_| m.mutant(&seeds)).collect::<Vec<_>>()
        };
        let a = run(7);
        assert_eq!(a, run(7));
        assert_ne!(a, run(8));
        assert!(a.iter().all(|m| m.len() <= 4096));
        assert!(a.iter().any(|m| m != &seeds[0]));
    }
}
