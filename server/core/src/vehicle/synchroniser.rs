//! Approximate-time synchronisation of the horizontal ping, the vertical ping and the
//! camera frame (ALGORITHM.md §9; the reference uses a slop of 0.35 s).
//!
//! The horizontal ping leads: each one is paired with the nearest vertical ping and the
//! nearest camera frame within the slop. A choice is final once that stream has a message
//! at or after the ping, or once any stream has moved more than the slop past it (streams
//! of one vehicle arrive in time order, so nothing nearer can still come). Each vertical
//! ping serves one set; a camera frame may serve several, so a 5 Hz camera does not halve
//! the 10 Hz sonar's frame rate as a one-use-per-message policy would.
//!
//! A companion stream the method does not use (the camera in stereo-only mode, the
//! vertical sonar in single-sonar mode) is [`Companion::Unused`]: its messages are
//! order-checked and discarded, and no set waits for it. The decision rests on one
//! watermark over all streams, so a stream lagging the others by more than the slop is
//! treated as missing for those sets (a late camera frame means a sonar-only set).
//!
//! The buffers are bounded ([`SyncLimits`]): a stream of messages far denser than the
//! slop (pings microseconds apart) would otherwise hold every message of 0.35 s. Past a
//! bound the oldest buffered message is dropped and counted ([`Synchroniser::overflowed`]):
//! refusing the newest instead would stall the stream for good (the oldest set waits for
//! messages that the refusals keep out), and the newest are the ones that can still
//! form sets. Dropping depends only on the messages, so a replayed log drops the same.

use std::collections::VecDeque;

use crate::error::{FieldError, positive};
use crate::sensors::{CameraFrame, SonarPing};
use crate::vehicle::SynchroniserState;

/// The three input streams.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// Horizontal sonar pings.
    Horizontal,
    /// Vertical sonar pings.
    Vertical,
    /// Camera frames.
    Camera,
}

/// A message refused by the synchroniser.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StreamError {
    /// Messages of one stream must arrive in time order.
    #[error("{stream:?} message at t = {stamp} s is not after the previous one at {last} s")]
    OutOfOrder {
        /// The stream.
        stream: Stream,
        /// The refused stamp.
        stamp: f64,
        /// The last accepted stamp.
        last: f64,
    },
}

/// One synchronised frame set.
#[derive(Debug, Clone, PartialEq)]
pub struct SyncedSet {
    /// The leading ping.
    pub horizontal: SonarPing,
    /// The nearest vertical ping within the slop.
    pub vertical: Option<SonarPing>,
    /// The nearest camera frame within the slop.
    pub camera: Option<CameraFrame>,
}

/// How a set uses a companion stream of the horizontal ping.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Companion {
    /// A set without a partner from this stream is dropped (and counted).
    Required,
    /// The nearest message is used if there is one within the slop.
    Optional,
    /// Messages are discarded; sets never wait for this stream.
    Unused,
}

/// The most a synchroniser buffers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SyncLimits {
    /// Messages per stream.
    pub max_items: usize,
    /// Bytes of all streams together ([`SonarPing::memory_bytes`],
    /// [`CameraFrame::memory_bytes`]).
    pub max_bytes: usize,
}

impl Default for SyncLimits {
    /// 64 messages a stream (6 s of a 10 Hz sonar; a set needs 0.7 s), 256 MiB in all
    /// (a 1024-beam × 2000-bin f32 ping is 8 MiB).
    fn default() -> Self {
        Self {
            max_items: 64,
            max_bytes: 256 << 20,
        }
    }
}

/// Buffers the three streams and emits frame sets.
#[derive(Debug)]
pub struct Synchroniser {
    slop: f64,
    limits: SyncLimits,
    vertical_use: Companion,
    camera_use: Companion,
    horizontal: VecDeque<SonarPing>,
    vertical: VecDeque<SonarPing>,
    camera: VecDeque<CameraFrame>,
    last: [Option<f64>; 3],
    watermark: f64,
    unpaired: u64,
    overflowed: u64,
}

impl Synchroniser {
    /// A synchroniser with the given slop (seconds), use of the vertical pings and camera
    /// frames, and bounds.
    pub fn new(
        slop: f64,
        vertical: Companion,
        camera: Companion,
        limits: SyncLimits,
    ) -> Result<Self, FieldError> {
        positive("synchroniser", "slop", slop)?;
        if limits.max_items == 0 {
            return Err(FieldError::new("synchroniser", "max_items", "must be at least 1"));
        }
        Ok(Self {
            slop,
            limits,
            vertical_use: vertical,
            camera_use: camera,
            horizontal: VecDeque::new(),
            vertical: VecDeque::new(),
            camera: VecDeque::new(),
            last: [None; 3],
            watermark: f64::NEG_INFINITY,
            unpaired: 0,
            overflowed: 0,
        })
    }

    /// Its buffers and stream positions.
    pub fn state(&self) -> SynchroniserState {
        SynchroniserState {
            horizontal: self.horizontal.iter().cloned().collect(),
            vertical: self.vertical.iter().cloned().collect(),
            camera: self.camera.iter().cloned().collect(),
            last: self.last,
            watermark: self.watermark,
            unpaired: self.unpaired,
            overflowed: self.overflowed,
        }
    }

    /// Takes back buffers and stream positions from [`Self::state`], keeping the slop and
    /// the companions' use.
    pub fn restore(&mut self, state: SynchroniserState) {
        self.horizontal = state.horizontal.into();
        self.vertical = state.vertical.into();
        self.camera = state.camera.into();
        self.last = state.last;
        self.watermark = state.watermark;
        self.unpaired = state.unpaired;
        self.overflowed = state.overflowed;
    }

    /// Stamp of the oldest horizontal ping still waiting for its set.
    pub fn oldest_pending(&self) -> Option<f64> {
        self.horizontal.front().map(SonarPing::stamp)
    }

    /// The newest stamp seen on any stream (−∞ before the first message).
    pub fn watermark(&self) -> f64 {
        self.watermark
    }

    /// Horizontal pings dropped for want of a vertical partner.
    pub fn unpaired(&self) -> u64 {
        self.unpaired
    }

    /// Messages dropped because a buffer was full ([`SyncLimits`]).
    pub fn overflowed(&self) -> u64 {
        self.overflowed
    }

    /// Bytes buffered now.
    pub fn buffered_bytes(&self) -> usize {
        let pings: usize = self
            .horizontal
            .iter()
            .chain(&self.vertical)
            .map(SonarPing::memory_bytes)
            .sum();
        pings + self.camera.iter().map(CameraFrame::memory_bytes).sum::<usize>()
    }

    /// Accepts a horizontal ping.
    pub fn push_horizontal(&mut self, ping: SonarPing) -> Result<(), StreamError> {
        self.admit(Stream::Horizontal, ping.stamp())?;
        self.horizontal.push_back(ping);
        self.bound();
        Ok(())
    }

    /// Accepts a vertical ping.
    pub fn push_vertical(&mut self, ping: SonarPing) -> Result<(), StreamError> {
        self.admit(Stream::Vertical, ping.stamp())?;
        if self.vertical_use != Companion::Unused {
            self.vertical.push_back(ping);
            self.bound();
        }
        Ok(())
    }

    /// Accepts a camera frame.
    pub fn push_camera(&mut self, frame: CameraFrame) -> Result<(), StreamError> {
        self.admit(Stream::Camera, frame.stamp())?;
        if self.camera_use != Companion::Unused {
            self.camera.push_back(frame);
            self.bound();
        }
        Ok(())
    }

    /// Drops the oldest messages until the buffers are within [`SyncLimits`].
    fn bound(&mut self) {
        let max = self.limits.max_items;
        let over = |n: usize| n.saturating_sub(max);
        let dropped = over(self.horizontal.len()) + over(self.vertical.len()) + over(self.camera.len());
        self.horizontal.drain(..over(self.horizontal.len()));
        self.vertical.drain(..over(self.vertical.len()));
        self.camera.drain(..over(self.camera.len()));
        self.overflowed += dropped as u64;
        let mut bytes = self.buffered_bytes();
        while bytes > self.limits.max_bytes {
            // The oldest message of any stream goes first.
            let fronts = [
                self.horizontal.front().map(SonarPing::stamp),
                self.vertical.front().map(SonarPing::stamp),
                self.camera.front().map(CameraFrame::stamp),
            ];
            let Some((oldest, _)) = fronts
                .iter()
                .enumerate()
                .filter_map(|(k, t)| t.map(|t| (k, t)))
                .min_by(|a, b| a.1.total_cmp(&b.1))
            else {
                break;
            };
            bytes -= match oldest {
                0 => self.horizontal.pop_front().map_or(0, |p| p.memory_bytes()),
                1 => self.vertical.pop_front().map_or(0, |p| p.memory_bytes()),
                _ => self.camera.pop_front().map_or(0, |c| c.memory_bytes()),
            };
            self.overflowed += 1;
        }
    }

    fn admit(&mut self, stream: Stream, stamp: f64) -> Result<(), StreamError> {
        let slot = &mut self.last[stream as usize];
        if let Some(last) = *slot
            && stamp <= last
        {
            return Err(StreamError::OutOfOrder { stream, stamp, last });
        }
        *slot = Some(stamp);
        self.watermark = self.watermark.max(stamp);
        Ok(())
    }

    /// Every frame set whose choices are final, oldest first.
    pub fn drain_ready(&mut self) -> Vec<SyncedSet> {
        self.drain(false)
    }

    /// Every remaining frame set, with what has arrived (the end of a stream).
    pub fn flush(&mut self) -> Vec<SyncedSet> {
        self.drain(true)
    }

    fn drain(&mut self, end: bool) -> Vec<SyncedSet> {
        let mut out = Vec::new();
        while let Some(t) = self.horizontal.front().map(SonarPing::stamp) {
            let passed = end || self.watermark > t + self.slop;
            let vertical_final = passed
                || self.vertical_use == Companion::Unused
                || self.vertical.back().is_some_and(|v| v.stamp() >= t);
            let camera_final = passed
                || self.camera_use == Companion::Unused
                || self.camera.back().is_some_and(|c| c.stamp() >= t);
            if !(vertical_final && camera_final) {
                break;
            }
            let horizontal = self.horizontal.pop_front().expect("front exists");
            let v = nearest(&self.vertical, t, self.slop, SonarPing::stamp);
            let c = nearest(&self.camera, t, self.slop, CameraFrame::stamp);
            let vertical = v.map(|k| {
                self.vertical.drain(..k);
                self.vertical.pop_front().expect("index in range")
            });
            if vertical.is_none() && self.vertical_use == Companion::Required {
                self.unpaired += 1;
                continue;
            }
            let camera = c.map(|k| {
                self.camera.drain(..k);
                self.camera[0].clone()
            });
            out.push(SyncedSet {
                horizontal,
                vertical,
                camera,
            });
        }
        // Nothing older than this can be chosen by a ping still to come.
        let horizon = self
            .horizontal
            .front()
            .map_or(self.watermark - self.slop, SonarPing::stamp)
            - self.slop;
        while self.vertical.front().is_some_and(|v| v.stamp() < horizon) {
            self.vertical.pop_front();
        }
        while self.camera.len() > 1 && self.camera[1].stamp() < horizon {
            self.camera.pop_front();
        }
        out
    }
}

/// Index of the message nearest to `t` within `slop`.
fn nearest<T>(queue: &VecDeque<T>, t: f64, slop: f64, stamp: impl Fn(&T) -> f64) -> Option<usize> {
    queue
        .iter()
        .enumerate()
        .map(|(k, m)| (k, (stamp(m) - t).abs()))
        .filter(|(_, d)| *d <= slop)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(k, _)| k)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::{LabelImage, RangeAxis, Samples};

    fn ping(t: f64) -> SonarPing {
        SonarPing::new(
            t,
            1,
            1,
            vec![0.0],
            RangeAxis::Uniform {
                start: 0.0,
                resolution: 0.1,
            },
            Samples::U8(vec![0]),
        )
        .unwrap()
    }
    /// A synchroniser with the reference's slop and the default bounds.
    fn default_sync(vertical: Companion, camera: Companion) -> Synchroniser {
        Synchroniser::new(0.35, vertical, camera, SyncLimits::default()).unwrap()
    }
    fn frame(t: f64) -> CameraFrame {
        CameraFrame::new(t, LabelImage::empty(1, 1).unwrap()).unwrap()
    }
    fn stamps(sets: &[SyncedSet]) -> Vec<(f64, Option<f64>, Option<f64>)> {
        sets.iter()
            .map(|s| {
                (
                    s.horizontal.stamp(),
                    s.vertical.as_ref().map(SonarPing::stamp),
                    s.camera.as_ref().map(CameraFrame::stamp),
                )
            })
            .collect()
    }

    #[test]
    fn pairs_10hz_sonars_with_a_5hz_camera_without_losing_pings() {
        let mut sync = default_sync(Companion::Required, Companion::Optional);
        let mut sets = Vec::new();
        for k in 0..10 {
            let t = k as f64 * 0.1;
            sync.push_horizontal(ping(t)).unwrap();
            sync.push_vertical(ping(t + 0.03)).unwrap();
            if k % 2 == 0 {
                sync.push_camera(frame(t + 0.01)).unwrap();
            }
            sets.extend(sync.drain_ready());
        }
        sets.extend(sync.flush());
        let got = stamps(&sets);
        assert_eq!(got.len(), 10, "{got:?}");
        for (k, (h, v, c)) in got.iter().enumerate() {
            assert!((h - k as f64 * 0.1).abs() < 1e-9);
            assert!((v.unwrap() - (h + 0.03)).abs() < 1e-9);
            let c = c.unwrap();
            assert!((c - h).abs() <= 0.1 + 1e-9, "frame {c} for ping {h}");
        }
    }

    #[test]
    fn waits_for_a_nearer_partner_and_decides_once_the_slop_has_passed() {
        let mut sync = default_sync(Companion::Optional, Companion::Optional);
        sync.push_horizontal(ping(1.0)).unwrap();
        sync.push_vertical(ping(0.8)).unwrap();
        assert!(
            sync.drain_ready().is_empty(),
            "a nearer vertical ping may still come"
        );
        sync.push_vertical(ping(1.05)).unwrap();
        assert!(sync.drain_ready().is_empty(), "a camera frame may still come");
        sync.push_horizontal(ping(1.4)).unwrap();
        assert_eq!(stamps(&sync.drain_ready()), vec![(1.0, Some(1.05), None)]);
    }

    #[test]
    fn drops_unpaired_pings_when_the_vertical_is_required() {
        let mut sync = default_sync(Companion::Required, Companion::Optional);
        sync.push_horizontal(ping(0.0)).unwrap();
        sync.push_vertical(ping(0.5)).unwrap();
        sync.push_camera(frame(0.6)).unwrap();
        sync.push_horizontal(ping(0.5)).unwrap();
        assert_eq!(stamps(&sync.drain_ready()), vec![(0.5, Some(0.5), Some(0.6))]);
        assert_eq!(sync.unpaired(), 1);
    }

    #[test]
    fn unused_streams_are_discarded_and_never_waited_for() {
        let mut sync = default_sync(Companion::Required, Companion::Unused);
        sync.push_camera(frame(0.0)).unwrap();
        sync.push_horizontal(ping(1.0)).unwrap();
        sync.push_vertical(ping(1.02)).unwrap();
        // Decided at once: the camera is not waited for, and its frame was not kept.
        assert_eq!(stamps(&sync.drain_ready()), vec![(1.0, Some(1.02), None)]);
        let mut single = default_sync(Companion::Unused, Companion::Optional);
        single.push_vertical(ping(1.0)).unwrap();
        single.push_horizontal(ping(1.0)).unwrap();
        single.push_camera(frame(1.01)).unwrap();
        assert_eq!(stamps(&single.drain_ready()), vec![(1.0, None, Some(1.01))]);
        // Unused streams are still order-checked.
        assert!(single.push_vertical(ping(0.5)).is_err());
    }

    #[test]
    fn refuses_a_bad_slop() {
        assert_eq!(
            Synchroniser::new(
                0.0,
                Companion::Required,
                Companion::Optional,
                SyncLimits::default()
            )
            .unwrap_err()
            .field,
            "slop"
        );
    }

    #[test]
    fn refuses_messages_out_of_time_order() {
        let mut sync = default_sync(Companion::Required, Companion::Optional);
        sync.push_vertical(ping(1.0)).unwrap();
        assert_eq!(
            sync.push_vertical(ping(0.9)),
            Err(StreamError::OutOfOrder {
                stream: Stream::Vertical,
                stamp: 0.9,
                last: 1.0
            })
        );
        // Other streams are independent.
        sync.push_horizontal(ping(0.9)).unwrap();
    }

    #[test]
    fn dense_streams_are_bounded_by_dropping_their_oldest_messages() {
        let limits = SyncLimits {
            max_items: 8,
            max_bytes: usize::MAX,
        };
        let mut sync = Synchroniser::new(0.35, Companion::Required, Companion::Optional, limits).unwrap();
        // Horizontal pings 10 µs apart, no vertical: no set can be decided within the slop.
        for k in 0..1000 {
            sync.push_horizontal(ping(k as f64 * 1e-5)).unwrap();
            assert!(sync.drain_ready().is_empty());
        }
        assert_eq!(sync.state().horizontal.len(), 8);
        assert_eq!(sync.overflowed(), 992);
        // The newest are the ones kept, so sets still form once a partner comes.
        sync.push_vertical(ping(0.00995)).unwrap();
        sync.push_vertical(ping(1.0)).unwrap();
        let sets = sync.drain_ready();
        assert_eq!(sets.len(), 1, "one vertical ping serves one set");
        assert_eq!(sets[0].vertical.as_ref().map(SonarPing::stamp), Some(0.00995));
        assert_eq!(sync.unpaired(), 7);

        let one = ping(0.0).memory_bytes();
        let limits = SyncLimits {
            max_items: 64,
            max_bytes: 3 * one,
        };
        let mut sync = Synchroniser::new(0.35, Companion::Required, Companion::Optional, limits).unwrap();
        sync.push_horizontal(ping(0.0)).unwrap();
        sync.push_vertical(ping(0.01)).unwrap();
        sync.push_horizontal(ping(0.02)).unwrap();
        sync.push_vertical(ping(0.03)).unwrap();
        assert!(sync.buffered_bytes() <= 3 * one);
        assert_eq!(sync.overflowed(), 1);
        assert_eq!(sync.oldest_pending(), Some(0.02), "the oldest message went first");
    }
}
