//! Ports for byte payloads behind a header (frames, heightmaps, Q-maps): the sender fills the
//! loaned shared memory in place through a bounds-checked [`PayloadWriter`], the receiver
//! reads the sample in place.

use std::fmt::Debug;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;

use super::ports::Receive;
use super::{ice, Svc, TransportError};

/// Writes a payload front to back into loaned shared memory. Every call is bounds-checked and
/// [`SliceOutbox::send_with`] refuses to send unless the payload was written exactly to its end,
/// so a layout mistake is an error, never a short or overrun message.
pub struct PayloadWriter<'a> {
    /// The part not written yet.
    rest: &'a mut [u8],
    at: usize,
    len: usize,
    service: &'a str,
}

impl<'a> PayloadWriter<'a> {
    fn new(bytes: &'a mut [u8], service: &'a str) -> Self {
        let len = bytes.len();
        Self {
            rest: bytes,
            at: 0,
            len,
            service,
        }
    }

    fn overrun(&self, wanted: usize) -> TransportError {
        TransportError::Message {
            service: self.service.to_string(),
            detail: format!(
                "payload overrun: {wanted} more bytes at offset {} of {}",
                self.at, self.len
            ),
        }
    }

    /// The next `len` bytes, to be filled by the caller (they start zeroed). Slices taken
    /// earlier stay valid, so a layout can hand out its parts together.
    pub fn bytes(&mut self, len: usize) -> Result<&'a mut [u8], TransportError> {
        if len > self.rest.len() {
            return Err(self.overrun(len));
        }
        let (head, tail) = std::mem::take(&mut self.rest).split_at_mut(len);
        self.rest = tail;
        self.at += len;
        Ok(head)
    }

    /// The next `count` f32 values (native endian), to be filled by the caller; the offset
    /// must already be a multiple of 4 (see [`PayloadWriter::align`]).
    pub fn f32s(&mut self, count: usize) -> Result<&'a mut [f32], TransportError> {
        let at = self.at;
        let service = self.service;
        let bytes = self.bytes(count * 4)?;
        bytemuck::try_cast_slice_mut(bytes).map_err(|e| TransportError::Message {
            service: service.to_string(),
            detail: format!("f32 values at offset {at} are not 4-byte aligned: {e:?}"),
        })
    }

    /// Copies `src` next.
    pub fn put(&mut self, src: &[u8]) -> Result<(), TransportError> {
        self.bytes(src.len())?.copy_from_slice(src);
        Ok(())
    }

    /// Copies `values` next as native-endian f32 bytes.
    pub fn put_f32s(&mut self, values: &[f32]) -> Result<(), TransportError> {
        self.put(bytemuck::cast_slice(values))
    }

    /// Zero padding up to the next multiple of `align` bytes.
    pub fn align(&mut self, align: usize) -> Result<(), TransportError> {
        let pad = self.at.div_ceil(align) * align - self.at;
        self.bytes(pad).map(|_| ())
    }

    /// Bytes written so far.
    pub fn written(&self) -> usize {
        self.at
    }
}

/// Sends `[u8]` payloads behind a header.
pub struct SliceOutbox<H: Debug + Copy + Default + ZeroCopySend + 'static> {
    pub(super) publisher: Publisher<Svc, [u8], H>,
    pub(super) notifier: Notifier<Svc>,
    pub(super) service: String,
}

impl<H: Debug + Copy + Default + ZeroCopySend + 'static> SliceOutbox<H> {
    /// Loans `len` bytes of shared memory (zeroed), lets `fill` finish the header (pre-set to
    /// `header`) and write the payload through the writer, and sends it — only if `fill`
    /// succeeded and wrote exactly `len` bytes.
    pub fn send_with<E: Into<TransportError>>(
        &self,
        header: H,
        len: usize,
        fill: impl FnOnce(&mut H, &mut PayloadWriter) -> Result<(), E>,
    ) -> Result<(), TransportError> {
        let mut sample = self
            .publisher
            .loan_slice(len)
            .map_err(|e| ice("loan", &self.service, e))?;
        let mut h = header;
        let mut writer = PayloadWriter::new(sample.payload_mut(), &self.service);
        fill(&mut h, &mut writer).map_err(Into::into)?;
        if writer.written() != len {
            return Err(TransportError::Message {
                service: self.service.clone(),
                detail: format!("payload short: {} of {len} bytes written", writer.written()),
            });
        }
        *sample.user_header_mut() = h;
        sample.send().map_err(|e| ice("send", &self.service, e))?;
        self.notifier
            .notify()
            .map_err(|e| ice("notify", &self.service, e))?;
        Ok(())
    }

    /// Sends `parts` back to back; each part starts at the next multiple of 4 bytes (zero padding).
    pub fn send_parts(&self, header: H, parts: &[&[u8]]) -> Result<(), TransportError> {
        let mut len = 0usize;
        for p in parts {
            len = len.div_ceil(4) * 4 + p.len();
        }
        self.send_with::<TransportError>(header, len, |_, out| {
            for p in parts {
                out.align(4)?;
                out.put(p)?;
            }
            Ok(())
        })
    }

    pub fn service(&self) -> &str {
        &self.service
    }
}

/// Receives `[u8]` payloads behind a header, zero-copy: the sample borrows shared memory.
pub struct SliceInbox<H: Debug + Copy + Default + ZeroCopySend + 'static> {
    pub(super) subscriber: Subscriber<Svc, [u8], H>,
    pub(super) listener: Listener<Svc>,
    pub(super) service: String,
}

/// A received slice sample: header and bytes live in shared memory until dropped.
pub type SliceSample<H> = Sample<Svc, [u8], H>;

impl<H: Debug + Copy + Default + ZeroCopySend + 'static> Receive for SliceInbox<H> {
    type Item = SliceSample<H>;

    fn receive(&self) -> Result<Option<SliceSample<H>>, TransportError> {
        self.subscriber
            .receive()
            .map_err(|e| ice("receive", &self.service, e))
    }

    fn listener(&self) -> &Listener<Svc> {
        &self.listener
    }

    fn service(&self) -> &str {
        &self.service
    }
}
