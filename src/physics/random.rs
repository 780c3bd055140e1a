//! The random-number generator every draw of the crate uses.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The generator used everywhere: ChaCha8 is portable and its stream is fixed by its
/// specification, so a seed gives the same numbers on every platform and release.
pub type Generator = ChaCha8Rng;

/// A generator from a seed, or from the operating system's entropy when there is none.
pub fn generator(seed: Option<u64>) -> Generator {
    match seed {
        Some(seed) => Generator::seed_from_u64(seed),
        None => Generator::from_os_rng(),
    }
}
