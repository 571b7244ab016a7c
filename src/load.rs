//! Loading a weights file: reading or memory-mapping it (without blocking on a FIFO), parsing and
//! checking it, and packing its weights at a precision. The one place the crate touches files.

use std::path::Path;

use crate::spread::{self, Spread};
use crate::weights::{self, WeightsFile};
use crate::{arena, frame, kernels, model::Network, Error, Model, Precision};

/// Weights files up to this size are read into memory; larger ones are memory-mapped.
pub const READ_BYTES: u64 = 64 << 20;

/// Opens `path` for reading if it is a regular file. Without blocking: opening a FIFO for
/// reading would otherwise wait (uninterruptibly) for a writer.
fn open_regular(path: &Path) -> Result<std::fs::File, Error> {
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut options = std::fs::OpenOptions::new();
    options.read(true);
    #[cfg(unix)]
    std::os::unix::fs::OpenOptionsExt::custom_flags(&mut options, libc::O_NONBLOCK);
    let file = options.open(path).map_err(io)?;
    let kind = file.metadata().map_err(io)?.file_type();
    if kind.is_file() {
        return Ok(file);
    }
    let what = if kind.is_dir() {
        "a directory"
    } else {
        #[cfg(unix)]
        {
            use std::os::unix::fs::FileTypeExt;
            if kind.is_fifo() {
                "a FIFO"
            } else if kind.is_socket() {
                "a socket"
            } else if kind.is_block_device() || kind.is_char_device() {
                "a device"
            } else {
                "something else"
            }
        }
        #[cfg(not(unix))]
        "something else"
    };
    Err(Error::NotAFile {
        path: path.to_path_buf(),
        what,
    })
}

/// Weights-file size from which batch-1 predictions split their products over `threads`.
/// Measured (`cargo bench --bench latency`, 2-core Xeon): `paper` (152 MB) 13.4 -> 7.4 ms with
/// 2 threads; `small` (4.4 MB), split even down to products of 2^16 multiply-adds, 0.39 -> 0.42
/// ms: its products are too short to pay for moving their inputs to the other core.
const SPLIT_BYTES: usize = 32 << 20;

impl Model {
    /// Reads and checks a weights file (a regular file: anything else is an
    /// [`Error::NotAFile`]). Files up to [`READ_BYTES`] are read into memory whole, so another
    /// process rewriting the file cannot disturb the load. Larger ones are memory-mapped and each
    /// tensor's pages are dropped once it is repacked, so the peak memory of loading stays near
    /// the model's size; such a file must not be truncated by another process while it loads (the
    /// read would fault). Once loaded, the model holds no reference to the file.
    pub fn load(path: impl AsRef<Path>) -> Result<Model, Error> {
        Model::load_with(path, Precision::F32)
    }

    /// [`Model::load`] with the weight matrices stored at `precision` (16 bits: half the bytes
    /// each prediction reads, int8 a quarter; the products still accumulate in f32).
    pub fn load_with(path: impl AsRef<Path>, precision: Precision) -> Result<Model, Error> {
        let path = path.as_ref();
        let io = |source| Error::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = open_regular(path)?;
        let len = file.metadata().map_err(io)?.len();
        if len <= READ_BYTES {
            let mut bytes = Vec::with_capacity(len as usize);
            // One more byte than allowed: a file that grew since the check is mapped instead.
            std::io::Read::read_to_end(&mut std::io::Read::take(&file, READ_BYTES + 1), &mut bytes)
                .map_err(io)?;
            if bytes.len() as u64 <= READ_BYTES {
                return Model::from_parsed(&bytes, None, precision);
            }
        }
        // SAFETY: the map is read-only and private to this call; the bytes are only read, and
        // copied out before the map is dropped. (Another process truncating the file during the
        // load would fault, as documented.)
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(io)?;
        let base = map.as_ptr() as usize;
        let release = |data: &[u8]| {
            #[cfg(unix)]
            {
                const PAGE: usize = 4096;
                let start = (data.as_ptr() as usize - base) & !(PAGE - 1);
                let end = data.as_ptr() as usize - base + data.len();
                // SAFETY: MADV_DONTNEED on a read-only shared file mapping only drops pages: a
                // later read faults them back in from the file, unchanged. A failure (e.g. a
                // larger page size) only leaves the pages resident.
                let _ = unsafe {
                    map.unchecked_advise_range(
                        memmap2::UncheckedAdvice::DontNeed,
                        start,
                        end - start,
                    )
                };
            }
            #[cfg(not(unix))]
            let _ = (data, base);
        };
        Model::from_parsed(&map, Some(&release), precision)
    }

    /// Parses and checks the bytes of a weights file: any malformed input is an `Err`.
    pub fn from_bytes(bytes: &[u8]) -> Result<Model, Error> {
        Model::from_bytes_with(bytes, Precision::F32)
    }

    /// [`Model::from_bytes`] at a weight precision (see [`Model::load_with`]).
    pub fn from_bytes_with(bytes: &[u8], precision: Precision) -> Result<Model, Error> {
        Model::from_parsed(bytes, None, precision)
    }

    fn from_parsed(
        bytes: &[u8],
        release: Option<weights::Release<'_>>,
        precision: Precision,
    ) -> Result<Model, Error> {
        kernels::requested().map_err(Error::Kernels)?;
        let file = WeightsFile::parse_with(bytes, release)?;
        let net = arena::with_arena(precision, || Network::load(file.tensors, &file.config))
            .map_err(|x| Error::Precision {
                precision: precision.name(),
                value: x,
            })??;
        let n_out = file.config.n_out;
        let spread = match file.metadata.get("spread") {
            Some(text) => Some(Spread::from_json(text, n_out)?),
            None => None,
        };
        let frames = file.config.history();
        if spread.is_some() && frames < spread::MIN_FRAMES {
            return Err(Error::Spread(format!(
                "it reads {} observed frames, the model {frames}",
                spread::MIN_FRAMES
            )));
        }
        Ok(Model {
            spread,
            precision,
            gains: frame::recipe_gains(&file.config),
            config: file.config,
            metadata: file.metadata,
            stats: file.stats,
            net,
            split_products: bytes.len() >= SPLIT_BYTES,
        })
    }
}
