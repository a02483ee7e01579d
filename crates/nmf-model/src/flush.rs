//! Subnormal floats flushed to zero where the fields compute.
//!
//! Trained weights and the activations and gradients they give can fall below f32's
//! smallest normal number (1.2·10⁻³⁸). Intel cores compute with such operands through a
//! microcode assist that is tens of times slower than a normal operation, so a model that
//! training left with a few thousand of them makes every layer slow. The fields never
//! need values that small: with flush-to-zero (results) and denormals-are-zero (operands)
//! they compute as zeros, at full speed. The mode is a per-thread register (MXCSR on
//! x86-64, FPCR on aarch64), so it is set where the work runs and put back afterwards:
//! a caller's threads keep their own floating-point mode.
//!
//! Rust assumes the default floating-point mode; in it, code evaluated at compile time
//! and at run time agree. They differ here only on values in the subnormal range, which
//! nothing in the fields depends on.

use std::marker::PhantomData;

#[cfg(target_arch = "x86_64")]
mod mode {
    use std::arch::asm;

    pub type Word = u32;

    /// MXCSR's flush-to-zero (bit 15) and denormals-are-zero (bit 6) flags.
    pub const FLUSH: Word = 0x8040;

    pub fn get() -> Word {
        let mut word: Word = 0;
        // SAFETY: `stmxcsr` stores the 4-byte register at the address of `word`.
        unsafe {
            asm!("stmxcsr [{}]", in(reg) &mut word, options(nostack, preserves_flags));
        }
        word
    }

    pub fn set(word: Word) {
        // SAFETY: `word` is a value read by `get` with at most the flush flags changed;
        // they change how subnormal values compute, nothing else.
        unsafe {
            asm!("ldmxcsr [{}]", in(reg) &word, options(nostack, preserves_flags, readonly));
        }
    }
}

#[cfg(target_arch = "aarch64")]
mod mode {
    use std::arch::asm;

    pub type Word = u64;

    /// FPCR's flush-to-zero flag (bit 24).
    pub const FLUSH: Word = 1 << 24;

    pub fn get() -> Word {
        let word: Word;
        // SAFETY: reading FPCR has no other effect.
        unsafe {
            asm!("mrs {}, fpcr", out(reg) word, options(nomem, nostack, preserves_flags));
        }
        word
    }

    pub fn set(word: Word) {
        // SAFETY: as on x86-64, only the flush flag differs from a value read by `get`.
        unsafe {
            asm!("msr fpcr, {}", in(reg) word, options(nomem, nostack, preserves_flags));
        }
    }
}

#[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
mod mode {
    pub type Word = u32;
    pub const FLUSH: Word = 0;
    pub fn get() -> Word {
        0
    }
    pub fn set(_: Word) {}
}

/// Flushing on the current thread until dropped; the thread's mode is then put back.
pub(crate) struct Flushing {
    previous: mode::Word,
    /// The register is the thread's: the guard must be dropped where it was made.
    _thread: PhantomData<*const ()>,
}

/// Sets the flush flags on the current thread; returns its mode before.
fn enable() -> mode::Word {
    let previous = mode::get();
    mode::set(previous | mode::FLUSH);
    previous
}

impl Flushing {
    pub(crate) fn new() -> Flushing {
        Flushing {
            previous: enable(),
            _thread: PhantomData,
        }
    }
}

impl Drop for Flushing {
    fn drop(&mut self) {
        mode::set(self.previous);
    }
}

/// Flushing on the current thread and on every thread of the current rayon pool (where
/// burn's CPU backend runs its operations) until dropped. Other work on that pool in the
/// meantime flushes too.
pub(crate) struct PoolFlushing {
    previous: Vec<mode::Word>,
    /// The calling thread, unless it is one of the pool's (the broadcast covers it then).
    _here: Option<Flushing>,
}

impl PoolFlushing {
    pub(crate) fn new() -> PoolFlushing {
        let previous = rayon::broadcast(|_| enable());
        PoolFlushing {
            previous,
            _here: rayon::current_thread_index().is_none().then(Flushing::new),
        }
    }
}

impl Drop for PoolFlushing {
    fn drop(&mut self) {
        let previous = &self.previous;
        rayon::broadcast(|ctx| mode::set(previous[ctx.index()]));
    }
}

/// Whether the current thread flushes subnormal numbers.
#[cfg(test)]
pub(crate) fn flushing() -> bool {
    mode::FLUSH != 0 && mode::get() & mode::FLUSH == mode::FLUSH
}

/// A product whose exact value is subnormal: zero when flushed.
#[cfg(test)]
pub(crate) fn tiny_product() -> f32 {
    std::hint::black_box(1e-20f32) * std::hint::black_box(1e-20f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_guard_flushes_until_dropped() {
        assert!(!flushing());
        assert!(tiny_product() > 0.0);
        {
            let _g = Flushing::new();
            if mode::FLUSH != 0 {
                assert!(flushing());
                assert_eq!(tiny_product(), 0.0);
            }
        }
        assert!(!flushing());
        assert!(tiny_product() > 0.0);
    }

    #[test]
    fn the_pool_flushes_until_dropped_and_is_then_as_before() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap();
        pool.install(|| {
            let before = rayon::broadcast(|_| flushing());
            assert_eq!(before, vec![false; 3]);
            {
                let _g = PoolFlushing::new();
                let during = rayon::broadcast(|_| (flushing(), tiny_product()));
                if mode::FLUSH != 0 {
                    assert!(during.iter().all(|&(f, p)| f && p == 0.0), "{during:?}");
                }
            }
            let after = rayon::broadcast(|_| (flushing(), tiny_product() > 0.0));
            assert_eq!(after, vec![(false, true); 3]);
        });
    }
}
