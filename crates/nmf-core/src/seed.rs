//! Seeds for independent random streams.

/// splitmix64: a well-mixed seed from an index or a combination of seeds, so that
/// neighbouring indices (slots, steps, objects) get independent streams and a stream
/// depends only on its index, never on the order work is done in.
pub fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}
