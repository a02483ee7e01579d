//! Mutations of valid inputs, for the fuzz tests of every reader (mesh, URDF, config,
//! manifest, Parquet, safetensors, model description): each test feeds a reader the
//! mutations of a valid file and asserts a clean error or a valid result, never a panic
//! or an abort. `NMF_FUZZ_CASES` sets the cases per target (default 256, the CI run;
//! the long runs in BENCHMARKS.md set 100000).

use proptest::prelude::*;
use proptest::sample::Index;

/// Cases per fuzz target: `NMF_FUZZ_CASES`, or 256.
pub fn cases() -> u32 {
    std::env::var("NMF_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(256)
}

/// The proptest configuration of a fuzz target: [`cases`] cases, and no file of
/// persisted failures in the source tree (a failure prints its input).
pub fn config() -> ProptestConfig {
    ProptestConfig {
        cases: cases(),
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// Values a number in a text file is replaced by: the ones readers get wrong.
const SPECIAL: &[&str] = &[
    "NaN",
    "nan",
    "inf",
    "-inf",
    "0",
    "-0",
    "-1",
    "1e300",
    "-1e300",
    "1e-300",
    "3e38",
    "1e9",
    "99999999999999999999",
    "0.0000001",
    "",
    "x",
    "1e",
    "--1",
    "18446744073709551616",
];

#[derive(Clone, Debug)]
enum Edit {
    Flip(Index, u8),
    Set(Index, u8),
    Insert(Index, Vec<u8>),
    Delete(Index, usize),
    Truncate(Index),
    /// Copies a span of the input to another place (repeats a line, an element, a chunk).
    Repeat(Index, usize, Index),
    /// Replaces the number at or after a place with one of [`SPECIAL`].
    Number(Index, usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<Index>(), 0u8..8).prop_map(|(i, b)| Edit::Flip(i, b)),
        (any::<Index>(), any::<u8>()).prop_map(|(i, b)| Edit::Set(i, b)),
        (any::<Index>(), proptest::collection::vec(any::<u8>(), 1..8))
            .prop_map(|(i, v)| Edit::Insert(i, v)),
        (any::<Index>(), 1usize..64).prop_map(|(i, n)| Edit::Delete(i, n)),
        any::<Index>().prop_map(Edit::Truncate),
        (any::<Index>(), 1usize..256, any::<Index>()).prop_map(|(i, n, j)| Edit::Repeat(i, n, j)),
        (any::<Index>(), 0..SPECIAL.len()).prop_map(|(i, k)| Edit::Number(i, k)),
    ]
}

fn apply(bytes: &mut Vec<u8>, e: &Edit) {
    let len = bytes.len();
    if len == 0 {
        if let Edit::Insert(_, v) = e {
            bytes.extend_from_slice(v);
        }
        return;
    }
    match e {
        Edit::Flip(i, b) => bytes[i.index(len)] ^= 1 << b,
        Edit::Set(i, b) => bytes[i.index(len)] = *b,
        Edit::Insert(i, v) => {
            let at = i.index(len + 1);
            bytes.splice(at..at, v.iter().copied());
        }
        Edit::Delete(i, n) => {
            let at = i.index(len);
            bytes.drain(at..(at + n).min(len));
        }
        Edit::Truncate(i) => bytes.truncate(i.index(len)),
        Edit::Repeat(i, n, j) => {
            let from = i.index(len);
            let span = bytes[from..(from + n).min(len)].to_vec();
            let to = j.index(len + 1);
            bytes.splice(to..to, span);
        }
        Edit::Number(i, k) => {
            let number = |b: u8| b.is_ascii_digit() || b == b'.' || b == b'-' || b == b'e';
            let Some(start) = (i.index(len)..len).find(|&p| bytes[p].is_ascii_digit()) else {
                return;
            };
            let start = (0..start)
                .rev()
                .take_while(|&p| number(bytes[p]))
                .last()
                .unwrap_or(start);
            let end = (start..len).find(|&p| !number(bytes[p])).unwrap_or(len);
            bytes.splice(start..end, SPECIAL[*k].bytes());
        }
    }
}

/// One to eight edits of `valid`: flipped, set, inserted, deleted, repeated bytes, a
/// truncation, numbers replaced by NaN, infinities, zeros, huge and malformed ones.
pub fn mutations(valid: Vec<u8>) -> impl Strategy<Value = Vec<u8>> {
    proptest::collection::vec(edit(), 1..8).prop_map(move |edits| {
        let mut bytes = valid.clone();
        for e in &edits {
            apply(&mut bytes, e);
        }
        bytes
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;

    #[test]
    fn mutations_change_the_input_and_reach_numbers() {
        let valid = b"<joint><limit lower=\"-2.5\" upper=\"2.5\"/></joint>".to_vec();
        let mut runner = TestRunner::deterministic();
        let strategy = mutations(valid.clone());
        let (mut changed, mut special) = (0, 0);
        for _ in 0..200 {
            let m = strategy.new_tree(&mut runner).unwrap().current();
            changed += usize::from(m != valid);
            let text = String::from_utf8_lossy(&m);
            special += usize::from(["NaN", "inf", "1e300"].iter().any(|s| text.contains(s)));
        }
        assert!(changed > 180, "{changed}");
        assert!(special > 5, "{special}");
    }
}
