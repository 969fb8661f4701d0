// RTP for one VP8 stream (RFC 3550 and RFC 7741): each encoded frame split
// into packets of at most `mtu` bytes, each with the 12-byte RTP header and
// VP8's one-byte payload descriptor (S set on a frame's first packet), the
// marker bit on its last. No sockets: the caller sends each packet.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

namespace crowddrone::server::janus {

struct RtpStream {
  std::uint8_t payload_type = 100;
  std::uint32_t ssrc = 0;
  std::uint16_t next_seq = 0;  ///< the next packet's sequence number (it wraps)
  std::size_t mtu = 1200;      ///< the most bytes a packet may hold (header included)
};

/// The packets of one frame with the 90 kHz `timestamp`, in order; advances
/// stream.next_seq. Throws std::invalid_argument for an empty frame or an mtu
/// that leaves no room for payload.
std::vector<std::vector<std::uint8_t>> packetize_vp8(RtpStream& stream,
                                                     std::span<const std::uint8_t> frame,
                                                     std::uint32_t timestamp);

/// The 90 kHz RTP timestamp of a moment, from Unix milliseconds (wrapping at
/// 2^32 ticks, about 13 hours).
std::uint32_t rtp_timestamp(double unix_ms);

}  // namespace crowddrone::server::janus

namespace crowddrone::server::janus {

/// An RTCP sender report (RFC 3550 6.4.1) for the stream at `unix_ms`: its
/// NTP time, the RTP timestamp of that moment, and the packets and payload
/// bytes sent so far. Janus latches the source's address from it, and sends
/// its viewers' keyframe requests back to where it came from.
std::vector<std::uint8_t> sender_report(std::uint32_t ssrc, double unix_ms, std::uint32_t rtp_ts,
                                        std::uint32_t packets, std::uint32_t octets);

/// Whether an RTCP datagram (a compound packet) holds a keyframe request: a
/// picture loss indication (PSFB, FMT 1) or a full intra request (FMT 4).
/// Anything malformed is no request.
bool asks_keyframe(std::span<const std::uint8_t> datagram);

}  // namespace crowddrone::server::janus
