//! The fast check of names and values for unprintable characters (ASCII a byte at a time,
//! the rest char by char) refuses exactly what the char-by-char rule refuses.

use proptest::prelude::*;
use tbcspn::{has_unprintable, is_unprintable};

proptest! {
    #![proptest_config(ProptestConfig::with_cases(5000))]
    #[test]
    fn the_fast_check_is_the_rule(s in any::<String>()) {
        prop_assert_eq!(has_unprintable(&s), s.chars().any(is_unprintable));
    }

    #[test]
    fn ascii_with_one_character_of_any_kind(prefix in "[ -~]{0,40}", c in any::<char>(), suffix in "[ -~]{0,40}") {
        let s = format!("{prefix}{c}{suffix}");
        prop_assert_eq!(has_unprintable(&s), is_unprintable(c));
    }
}

#[test]
fn every_ascii_byte_and_the_invisible_ones() {
    for b in 0u8..=0x7f {
        let s = format!("abc{}def", b as char);
        assert_eq!(has_unprintable(&s), b < 0x20 || b == 0x7f, "byte {b:#x}");
    }
    for c in [
        '\u{0085}', '\u{00AD}', '\u{200B}', '\u{202E}', '\u{2066}', '\u{FEFF}',
    ] {
        assert!(has_unprintable(&format!("radar{c}1")), "{c:?}");
    }
    // Default-ignorable ones an outside reviewer got through the earlier list: a tag, a
    // variation selector, the combining grapheme joiner, the Hangul fillers.
    for c in [
        '\u{E0001}',
        '\u{E007F}',
        '\u{FE0F}',
        '\u{E0100}',
        '\u{034F}',
        '\u{115F}',
        '\u{3164}',
        '\u{FFA0}',
        '\u{180B}',
    ] {
        assert!(has_unprintable(&format!("radar{c}1")), "{c:?}");
    }
    assert!(!has_unprintable("Zürich ✈ radar/1"));
}
