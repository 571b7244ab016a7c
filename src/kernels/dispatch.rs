//! The instruction set of the products and small kernels, chosen once per process.

use std::sync::OnceLock;

/// The instruction set the weight products run on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// Plain Rust with `f32::mul_add` (vectorised by the compiler where the target allows).
    Portable,
    /// x86-64 AVX2 with FMA (and F16C): register blocks of up to 6 rows x 16 columns.
    Avx2,
    /// x86-64 AVX-512F: register blocks of up to 28 rows x 16 columns, or for more rows 12 x 32
    /// (two panels); the next panels prefetched into L2 while the first row block runs.
    Avx512,
}

impl Isa {
    /// Every path this CPU can run, fastest last.
    pub fn available() -> &'static [Isa] {
        static AVAILABLE: OnceLock<Vec<Isa>> = OnceLock::new();
        AVAILABLE.get_or_init(Isa::detect)
    }

    fn detect() -> Vec<Isa> {
        let mut v = vec![Isa::Portable];
        #[cfg(target_arch = "x86_64")]
        {
            // F16C (float16 loads) came with every AVX2 CPU.
            let avx2 = std::is_x86_feature_detected!("avx2")
                && std::is_x86_feature_detected!("fma")
                && std::is_x86_feature_detected!("f16c");
            if avx2 {
                v.push(Isa::Avx2);
            }
            if std::is_x86_feature_detected!("avx512f") && avx2 {
                v.push(Isa::Avx512);
            }
        }
        v
    }

    pub fn name(self) -> &'static str {
        match self {
            Isa::Portable => "portable",
            Isa::Avx2 => "avx2+fma",
            Isa::Avx512 => "avx512f",
        }
    }
}

/// The names `STPOTR_KERNELS` takes: each path's short name and the one [`Isa::name`] prints.
const NAMES: [(&str, Isa); 5] = [
    ("portable", Isa::Portable),
    ("avx2", Isa::Avx2),
    ("avx2+fma", Isa::Avx2),
    ("avx512", Isa::Avx512),
    ("avx512f", Isa::Avx512),
];

/// The path `STPOTR_KERNELS` names (None: unset or empty), or an error naming the variable's
/// value and the names it takes. Loading a model and `kernels()` in Python check it, so a
/// misspelt name is refused rather than ignored.
pub fn requested() -> Result<Option<Isa>, String> {
    let wanted = match std::env::var("STPOTR_KERNELS") {
        Ok(w) if !w.is_empty() => w,
        _ => return Ok(None),
    };
    NAMES
        .iter()
        .find(|(n, _)| *n == wanted)
        .map(|&(_, isa)| Some(isa))
        .ok_or_else(|| {
            let names: Vec<&str> = NAMES.iter().map(|(n, _)| *n).collect();
            format!(
                "STPOTR_KERNELS={wanted:?} is not a kernel path: one of {}",
                names.join(", ")
            )
        })
}

/// The path used by [`Matrix::gemm`]: the one `STPOTR_KERNELS` names if this CPU has it, else
/// the fastest available. Fixed at first use.
pub fn isa() -> Isa {
    static ISA: OnceLock<Isa> = OnceLock::new();
    *ISA.get_or_init(|| {
        let available = Isa::available();
        match requested() {
            Ok(Some(i)) if available.contains(&i) => i,
            _ => *available.last().unwrap_or(&Isa::Portable),
        }
    })
}

/// Defines `$name`, which runs `$imp` (an `#[inline(always)]` function) compiled for the chosen
/// path ([`isa`]): AVX-512 or AVX2 registers for the compiler's vectorisation of the small
/// kernels (attention, LayerNorm, tanh). The arithmetic is the same on every path: Rust never
/// fuses or reorders floating-point operations, whatever the register width.
macro_rules! with_avx2 {
    ($(#[$m:meta])* $vis:vis fn $name:ident / $fast:ident ($($arg:ident: $ty:ty),* $(,)?) => $imp:path) => {
        $(#[$m])*
        $vis fn $name($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2,fma")]
                unsafe fn $fast($($arg: $ty),*) {
                    $imp($($arg),*)
                }
                #[target_feature(enable = "avx512f,avx2,fma")]
                unsafe fn wide($($arg: $ty),*) {
                    $imp($($arg),*)
                }
                match $crate::kernels::isa() {
                    // SAFETY: a path is only chosen when the CPU has its features
                    // (`Isa::detect`).
                    $crate::kernels::Isa::Avx512 => return unsafe { wide($($arg),*) },
                    $crate::kernels::Isa::Avx2 => return unsafe { $fast($($arg),*) },
                    $crate::kernels::Isa::Portable => {}
                }
            }
            $imp($($arg),*)
        }
    };
}
pub(crate) use with_avx2;
