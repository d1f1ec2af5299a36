//! Arrays that either own their elements or view them in a shared byte
//! buffer — a memory-mapped cache file, or the buffer a file was read into —
//! without copying (`docs/perf.md` § Loading a cache).
//!
//! A [`Slab`] reads like a `&[T]` and is cheap to clone (a shared view only
//! bumps a reference count). Mutation ([`Slab::to_mut`]) first copies a
//! shared view into a vector of its own, so building and appending trees
//! works on either kind.

use std::fmt;
use std::ops::{Deref, Range};
use std::sync::Arc;

/// Bytes that stay where they are for as long as they live: a `Vec<u8>`
/// that is never resized, or a read-only memory map. `as_ref` must return
/// the same slice every time (a [`Slab`] checked its bounds and alignment
/// once, when it was made; a source that moves its bytes would make it
/// panic, never read out of bounds).
pub type ByteSource = Arc<dyn AsRef<[u8]> + Send + Sync>;

/// A read-only array of plain-old-data `T`, owned or viewed in a
/// [`ByteSource`].
#[derive(Clone)]
pub struct Slab<T: bytemuck::Pod> {
    repr: Repr<T>,
}

#[derive(Clone)]
enum Repr<T> {
    Owned(Vec<T>),
    Shared { source: ByteSource, bytes: Range<usize> },
}

impl<T: bytemuck::Pod> Slab<T> {
    /// A view of `len` elements at byte `offset` of `source` when that range
    /// is in bounds and aligned for `T` (and `T` is not zero-sized),
    /// otherwise `None` (the caller then copies).
    #[must_use]
    pub fn shared(source: &ByteSource, offset: usize, len: usize) -> Option<Self> {
        if size_of::<T>() == 0 {
            return None;
        }
        let size = len.checked_mul(size_of::<T>())?;
        let end = offset.checked_add(size)?;
        let bytes = (*source).as_ref().as_ref().get(offset..end)?;
        bytemuck::try_cast_slice::<u8, T>(bytes).ok()?;
        Some(Self { repr: Repr::Shared { source: Arc::clone(source), bytes: offset..end } })
    }

    /// Whether the elements live in a shared buffer (not copied).
    #[must_use]
    pub fn is_shared(&self) -> bool {
        matches!(self.repr, Repr::Shared { .. })
    }

    /// Copies the elements out of a shared buffer (if they are in one), so
    /// that this array no longer depends on it.
    pub fn make_owned(&mut self) {
        self.to_mut();
    }

    /// The elements as a vector to change, copying them out of a shared
    /// buffer first.
    pub fn to_mut(&mut self) -> &mut Vec<T> {
        if let Repr::Shared { .. } = self.repr {
            self.repr = Repr::Owned(self.deref().to_vec());
        }
        match &mut self.repr {
            Repr::Owned(v) => v,
            Repr::Shared { .. } => unreachable!("made owned above"),
        }
    }
}

impl<T: bytemuck::Pod> Deref for Slab<T> {
    type Target = [T];
    #[inline]
    fn deref(&self) -> &[T] {
        match &self.repr {
            Repr::Owned(v) => v,
            Repr::Shared { source, bytes } => bytemuck::cast_slice(&(**source).as_ref()[bytes.clone()]),
        }
    }
}

impl<T: bytemuck::Pod> From<Vec<T>> for Slab<T> {
    fn from(v: Vec<T>) -> Self {
        Self { repr: Repr::Owned(v) }
    }
}

impl<T: bytemuck::Pod> Default for Slab<T> {
    fn default() -> Self {
        Vec::new().into()
    }
}

impl<T: bytemuck::Pod + PartialEq> PartialEq for Slab<T> {
    fn eq(&self, other: &Self) -> bool {
        self[..] == other[..]
    }
}

impl<T: bytemuck::Pod + fmt::Debug> fmt::Debug for Slab<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let kind = if self.is_shared() { "shared" } else { "owned" };
        write!(f, "Slab<{}>({kind}, {} elements)", std::any::type_name::<T>(), self.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shared_views_read_the_bytes_and_copy_on_write() {
        let words: Vec<u32> = (0..64).map(|i| i * 7 + 1).collect();
        let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
        // A Vec<u8>'s buffer may sit at any address: find an aligned offset.
        let source: ByteSource = Arc::new(bytes);
        let base = (*source).as_ref().as_ptr() as usize;
        let skip = (4 - base % 4) % 4;
        let n = (64 * 4 - skip) / 4;
        let s = Slab::<u32>::shared(&source, skip, n).expect("aligned and in bounds");
        assert!(s.is_shared());
        let expect: Vec<u32> = (0..n)
            .map(|i| u32::from_le_bytes((*source).as_ref()[skip + 4 * i..skip + 4 * i + 4].try_into().unwrap()))
            .collect();
        assert_eq!(&s[..], &expect[..]);
        // Out of bounds, overflowing or misaligned: refused.
        assert!(Slab::<u32>::shared(&source, skip, n + 1).is_none());
        assert!(Slab::<u32>::shared(&source, usize::MAX, 1).is_none());
        assert!(Slab::<u32>::shared(&source, 0, usize::MAX).is_none());
        assert!(Slab::<u32>::shared(&source, skip + 1, 2).is_none());
        // Clones share; a change copies first and leaves the others alone.
        let mut t = s.clone();
        t.to_mut().push(5);
        assert!(!t.is_shared() && s.is_shared());
        assert_eq!(&t[..n], &s[..]);
        assert_eq!(t[n], 5);
        assert_eq!(s, Slab::from(expect));
    }
}
