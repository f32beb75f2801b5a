//! Owen-scrambled Sobol' points with random access, for `scheme = "sobol"`.
//!
//! Point n (0-based) of the Sobol' sequence in dimension j is x = ⊕ₖ bₖ(n) vⱼₖ, the XOR
//! of the direction numbers vⱼₖ over the binary digits bₖ(n) of n (natural order: the
//! first 2ᵐ points are a (t, m, s)-net in every order). Dimension 0 is van der Corput
//! (vₖ = 2³¹⁻ᵏ); dimension j ≥ 1 has Joe and Kuo's primitive polynomial (degree s,
//! coefficients a) and initial numbers mₖ ("new-joe-kuo-6", D6 criterion, the `sobol`
//! crate's table): vₖ = mₖ 2³¹⁻ᵏ for k < s, then
//! vₖ = vₖ₋ₛ ⊕ (vₖ₋ₛ ≫ s) ⊕ ⊕ᵢ₌₁..ₛ₋₁ aₛ₋₁₋ᵢ vₖ₋ᵢ.
//!
//! Scrambling is Owen's nested uniform scramble in the hash-based form of Burley
//! (2020): reverse the 32 bits, apply a seeded hash in which every output bit is its
//! input bit flipped by a function of the less significant bits only (additions and
//! multiplications carry upward), reverse back — so the scrambled points keep the net
//! property, one independent scramble per dimension and replicate. The 21 digits below
//! the 32nd are uniform per point, so every uniform is a full-precision double in (0, 1).
//! Random access keeps a sample's uniforms the same whatever the thread or shard.

/// Most dimensions the table holds.
pub const MAX_DIMS: usize = 1000;

/// The direction numbers and scramble seeds of a point set.
#[derive(Debug, Clone)]
pub struct SobolPoints {
    directions: Vec<[u32; 32]>,
    seed: u64,
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A scramble of the reversed bits: each output bit is its input bit flipped by a
/// function of the lower bits (xor with an even multiple, add, multiply by an odd
/// number all carry upward only).
fn nested_hash(mut x: u32, seed: u32) -> u32 {
    x ^= x.wrapping_mul(0x3d20_adea);
    x = x.wrapping_add(seed);
    x = x.wrapping_mul((seed >> 16) | 1);
    x ^= x.wrapping_mul(0x0552_6c56);
    x ^= x.wrapping_mul(0x53a2_2864);
    x
}

impl SobolPoints {
    /// The first `dims` dimensions, scrambled with `seed` (`None` when `dims` exceeds
    /// [`MAX_DIMS`]).
    pub fn new(dims: usize, seed: u64) -> Option<SobolPoints> {
        if dims > MAX_DIMS {
            return None;
        }
        // The table is decompressed once per process, not per sampler (a flight study
        // builds one sampler per flight time).
        static TABLE: std::sync::OnceLock<sobol::params::JoeKuoD6> = std::sync::OnceLock::new();
        let table = (dims > 1).then(|| TABLE.get_or_init(sobol::params::JoeKuoD6::standard));
        let mut directions = Vec::with_capacity(dims);
        for j in 0..dims {
            let mut v = [0u32; 32];
            match (j, table) {
                (0, _) | (_, None) => {
                    for (k, vk) in v.iter_mut().enumerate() {
                        *vk = 1u32 << (31 - k);
                    }
                }
                (_, Some(t)) => {
                    let p = &t.dim_params[j - 1];
                    let s = p.m.len();
                    for k in 0..32 {
                        v[k] = if k < s {
                            p.m[k] << (31 - k)
                        } else {
                            let mut x = v[k - s] ^ (v[k - s] >> s);
                            for i in 1..s {
                                if (p.a >> (s - 1 - i)) & 1 == 1 {
                                    x ^= v[k - i];
                                }
                            }
                            x
                        };
                    }
                }
            }
            directions.push(v);
        }
        Some(SobolPoints { directions, seed })
    }

    /// The unscrambled 32-bit digits of point `n` in dimension `j`.
    pub fn digits(&self, n: u64, j: usize) -> u32 {
        let v = &self.directions[j];
        let mut x = 0u32;
        let mut m = n;
        let mut k = 0;
        while m != 0 && k < 32 {
            if m & 1 == 1 {
                x ^= v[k];
            }
            m >>= 1;
            k += 1;
        }
        x
    }

    /// The scrambled uniform of point `n` of replicate `r` in dimension `j`, in (0, 1).
    pub fn uniform(&self, n: u64, j: usize, r: u64) -> f64 {
        let key = splitmix(self.seed ^ splitmix(r.wrapping_mul(0x1_0000_0001) ^ j as u64));
        let x = self.digits(n, j).reverse_bits();
        let x = nested_hash(x, key as u32).reverse_bits();
        let low = splitmix(key ^ splitmix(n)) >> 11;
        (x as f64 + (low as f64 + 0.5) / (1u64 << 53) as f64) / 4_294_967_296.0
    }
}
