//! Object store for large assets. [`LocalObjects`] keeps objects as files under
//! a root directory. Writes go to a temporary file that is fsynced and renamed
//! into place on [`ObjectWriter::commit`], then the directory is fsynced, so an
//! acknowledged object survives a crash and a failed upload leaves nothing.

use std::path::{Path, PathBuf};
use std::pin::Pin;

use async_trait::async_trait;
use tokio::io::{AsyncRead, AsyncWriteExt};

use crate::error::{Error, Result};

/// A readable object body.
pub type ObjectReader = Pin<Box<dyn AsyncRead + Send>>;

/// An object store: write-once objects addressed by `/`-separated keys of
/// `[A-Za-z0-9._-]` segments.
#[async_trait]
pub trait Objects: Send + Sync + std::fmt::Debug {
    /// Starts writing `key`; nothing is visible until the writer commits.
    async fn writer(&self, key: &str) -> Result<Box<dyn ObjectWriter>>;
    /// Opens `key` for reading; [`Error::NotFound`] if absent.
    async fn reader(&self, key: &str) -> Result<ObjectReader>;
    /// Deletes `key`; deleting a missing object succeeds.
    async fn delete(&self, key: &str) -> Result<()>;
}

/// An object being written.
#[async_trait]
pub trait ObjectWriter: Send {
    /// Appends bytes.
    async fn write(&mut self, chunk: &[u8]) -> Result<()>;
    /// Makes the object durable and visible under its key.
    async fn commit(self: Box<Self>) -> Result<()>;
    /// Discards the partial object.
    async fn abort(self: Box<Self>);
}

/// Objects stored as files under a root directory.
#[derive(Debug, Clone)]
pub struct LocalObjects {
    root: PathBuf,
}

fn check_key(key: &str) -> Result<()> {
    let ok = !key.is_empty()
        && key.split('/').all(|seg| {
            !seg.is_empty()
                && seg != "."
                && seg != ".."
                && seg.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_' || b == b'.')
        });
    if ok { Ok(()) } else { Err(Error::invalid(format!("invalid object key {key:?}"))) }
}

impl LocalObjects {
    /// Opens (creating if needed) a store rooted at `root`. A `file://` prefix is
    /// accepted.
    pub async fn open(root: impl AsRef<Path>) -> Result<LocalObjects> {
        let root = root.as_ref();
        let root = match root.to_str().and_then(|s| s.strip_prefix("file://")) {
            Some(stripped) => PathBuf::from(stripped),
            None => root.to_path_buf(),
        };
        tokio::fs::create_dir_all(root.join(".tmp")).await?;
        Ok(LocalObjects { root })
    }

    fn path(&self, key: &str) -> Result<PathBuf> {
        check_key(key)?;
        Ok(self.root.join(key))
    }
}

#[async_trait]
impl Objects for LocalObjects {
    async fn writer(&self, key: &str) -> Result<Box<dyn ObjectWriter>> {
        let dest = self.path(key)?;
        let tmp = self.root.join(".tmp").join(uuid::Uuid::new_v4().simple().to_string());
        let file = tokio::fs::File::create(&tmp).await?;
        Ok(Box::new(LocalWriter { file: Some(file), tmp, dest }))
    }

    async fn reader(&self, key: &str) -> Result<ObjectReader> {
        let path = self.path(key)?;
        match tokio::fs::File::open(&path).await {
            Ok(f) => Ok(Box::pin(f)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Err(Error::not_found("object", key)),
            Err(e) => Err(e.into()),
        }
    }

    async fn delete(&self, key: &str) -> Result<()> {
        let path = self.path(key)?;
        match tokio::fs::remove_file(&path).await {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(e) => Err(e.into()),
        }
    }
}

struct LocalWriter {
    file: Option<tokio::fs::File>,
    tmp: PathBuf,
    dest: PathBuf,
}

#[async_trait]
impl ObjectWriter for LocalWriter {
    async fn write(&mut self, chunk: &[u8]) -> Result<()> {
        let file = self.file.as_mut().ok_or_else(|| Error::Object("writer already closed".into()))?;
        file.write_all(chunk).await?;
        Ok(())
    }

    async fn commit(mut self: Box<Self>) -> Result<()> {
        let mut file = self.file.take().ok_or_else(|| Error::Object("writer already closed".into()))?;
        file.flush().await?;
        file.sync_all().await?;
        drop(file);
        let parent = self.dest.parent().map(Path::to_path_buf);
        if let Some(parent) = &parent {
            tokio::fs::create_dir_all(parent).await?;
        }
        tokio::fs::rename(&self.tmp, &self.dest).await?;
        if let Some(parent) = parent {
            // Persist the rename itself.
            let dir = tokio::fs::File::open(&parent).await?;
            dir.sync_all().await?;
        }
        Ok(())
    }

    async fn abort(mut self: Box<Self>) {
        self.file = None;
        let _ = tokio::fs::remove_file(&self.tmp).await;
    }
}

impl Drop for LocalWriter {
    fn drop(&mut self) {
        // Dropped without commit (e.g. the upload stream was cancelled).
        if self.file.is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tokio::io::AsyncReadExt;

    #[tokio::test]
    async fn write_commit_read_delete() {
        let dir = tempfile::tempdir().expect("tempdir");
        let store = LocalObjects::open(dir.path()).await.expect("open");
        let mut w = store.writer("a/b/c.bin").await.expect("writer");
        w.write(b"hello ").await.expect("write");
        w.write(b"world").await.expect("write");
        assert!(store.reader("a/b/c.bin").await.is_err(), "invisible before commit");
        w.commit().await.expect("commit");
        let mut buf = Vec::new();
        store.reader("a/b/c.bin").await.expect("reader").read_to_end(&mut buf).await.expect("read");
        assert_eq!(buf, b"hello world");
        let w = store.writer("x").await.expect("writer");
        w.abort().await;
        assert!(store.reader("x").await.is_err());
        store.delete("a/b/c.bin").await.expect("delete");
        assert!(store.reader("a/b/c.bin").await.is_err());
        assert!(store.writer("../evil").await.is_err());
    }
}
