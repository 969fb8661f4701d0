#include "server/janus/rtp.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace crowddrone::server::janus {

namespace {

constexpr std::size_t rtp_header_bytes = 12;
constexpr std::size_t vp8_descriptor_bytes = 1;

void put16(std::vector<std::uint8_t>& out, std::size_t at, std::uint16_t v) {
  out[at] = static_cast<std::uint8_t>(v >> 8);
  out[at + 1] = static_cast<std::uint8_t>(v);
}

void put32(std::vector<std::uint8_t>& out, std::size_t at, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) out[at + i] = static_cast<std::uint8_t>(v >> (24 - 8 * i));
}

}  // namespace

std::vector<std::vector<std::uint8_t>> packetize_vp8(RtpStream& stream,
                                                     std::span<const std::uint8_t> frame,
                                                     std::uint32_t timestamp) {
  if (frame.empty()) throw std::invalid_argument("rtp: an empty VP8 frame");
  if (stream.mtu <= rtp_header_bytes + vp8_descriptor_bytes)
    throw std::invalid_argument("rtp: an mtu of " + std::to_string(stream.mtu) +
                                " bytes leaves no room for payload");
  const std::size_t room = stream.mtu - rtp_header_bytes - vp8_descriptor_bytes;
  std::vector<std::vector<std::uint8_t>> packets;
  packets.reserve((frame.size() + room - 1) / room);
  for (std::size_t at = 0; at < frame.size(); at += room) {
    const std::size_t n = std::min(room, frame.size() - at);
    const bool first = at == 0, last = at + n == frame.size();
    std::vector<std::uint8_t>& p =
        packets.emplace_back(rtp_header_bytes + vp8_descriptor_bytes + n);
    p[0] = 0x80;  // version 2, no padding, no extension, no CSRC
    p[1] = static_cast<std::uint8_t>((last ? 0x80 : 0x00) | (stream.payload_type & 0x7f));
    put16(p, 2, stream.next_seq++);
    put32(p, 4, timestamp);
    put32(p, 8, stream.ssrc);
    // X = 0, R = 0, N = 0, S = start of the partition, PID = 0.
    p[rtp_header_bytes] = first ? 0x10 : 0x00;
    std::copy_n(frame.begin() + static_cast<std::ptrdiff_t>(at), n,
                p.begin() + static_cast<std::ptrdiff_t>(rtp_header_bytes + vp8_descriptor_bytes));
  }
  return packets;
}

std::uint32_t rtp_timestamp(double unix_ms) {
  const double ticks = std::floor(unix_ms * 90.0);
  return static_cast<std::uint32_t>(std::fmod(ticks, 4294967296.0));
}

}  // namespace crowddrone::server::janus

namespace crowddrone::server::janus {

std::vector<std::uint8_t> sender_report(std::uint32_t ssrc, double unix_ms, std::uint32_t rtp_ts,
                                        std::uint32_t packets, std::uint32_t octets) {
  std::vector<std::uint8_t> p(28);
  p[0] = 0x80;     // version 2, no padding, no report blocks
  p[1] = 200;      // SR
  put16(p, 2, 6);  // length in 32-bit words, less one
  put32(p, 4, ssrc);
  // NTP time: seconds since 1900 and the fraction.
  constexpr double unix_to_ntp_s = 2208988800.0;
  const double seconds = unix_ms / 1000.0 + unix_to_ntp_s;
  const double whole = std::floor(seconds);
  put32(p, 8, static_cast<std::uint32_t>(whole));
  put32(p, 12, static_cast<std::uint32_t>((seconds - whole) * 4294967296.0));
  put32(p, 16, rtp_ts);
  put32(p, 20, packets);
  put32(p, 24, octets);
  return p;
}

bool asks_keyframe(std::span<const std::uint8_t> d) {
  std::size_t at = 0;
  while (at + 4 <= d.size()) {
    if ((d[at] >> 6) != 2) return false;  // not RTCP version 2
    const std::size_t words = (static_cast<std::size_t>(d[at + 2]) << 8) | d[at + 3];
    const std::size_t bytes = (words + 1) * 4;
    if (at + bytes > d.size()) return false;
    const std::uint8_t type = d[at + 1], fmt = d[at] & 0x1f;
    if (type == 206 && (fmt == 1 || fmt == 4)) return true;
    at += bytes;
  }
  return false;
}

}  // namespace crowddrone::server::janus
