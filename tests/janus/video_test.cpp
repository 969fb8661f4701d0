// The WebRTC video's sending side without Janus: the RTP packets of a frame
// (RFC 3550 and 7741), the VP8 encoder checked by FFmpeg's own VP8 decoder,
// and the sender's datagrams read on loopback and decoded back to the picture.
extern "C" {
#include <libavcodec/avcodec.h>
#include <libavutil/frame.h>
}
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <map>
#include <nlohmann/json.hpp>

#include "server/janus/rtp.hpp"
#include "server/janus/sender.hpp"
#include "server/janus/vp8_encoder.hpp"

using namespace crowddrone;
using namespace crowddrone::server::janus;

namespace {

// A picture that moves with `t`: a bright square on a gradient.
sim::Image picture(int w, int h, int t) {
  sim::Image im;
  im.width = w;
  im.height = h;
  im.bgr.resize(static_cast<std::size_t>(w) * h * 3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const bool square = std::abs(x - (40 + 4 * t) % w) < 30 && std::abs(y - h / 2) < 30;
      auto* p = &im.bgr[(static_cast<std::size_t>(y) * w + x) * 3];
      p[0] = static_cast<std::uint8_t>(square ? 250 : x * 255 / w);
      p[1] = static_cast<std::uint8_t>(square ? 250 : y * 255 / h);
      p[2] = static_cast<std::uint8_t>(square ? 250 : 60);
    }
  return im;
}

// FFmpeg's VP8 decoder: the luma plane of each frame it decodes.
struct Decoder {
  AVCodecContext* c = nullptr;
  AVPacket* packet = av_packet_alloc();
  AVFrame* frame = av_frame_alloc();
  Decoder() {
    const AVCodec* vp8 = avcodec_find_decoder(AV_CODEC_ID_VP8);
    REQUIRE(vp8 != nullptr);
    c = avcodec_alloc_context3(vp8);
    REQUIRE(avcodec_open2(c, vp8, nullptr) == 0);
  }
  ~Decoder() {
    av_frame_free(&frame);
    av_packet_free(&packet);
    avcodec_free_context(&c);
  }
  // The decoded frame's mean luma, or -1 when the decoder gave none.
  double decode(const std::vector<std::uint8_t>& bytes) {
    packet->data = const_cast<std::uint8_t*>(bytes.data());
    packet->size = static_cast<int>(bytes.size());
    if (avcodec_send_packet(c, packet) < 0) return -1;
    if (avcodec_receive_frame(c, frame) < 0) return -1;
    double sum = 0;
    for (int y = 0; y < frame->height; ++y)
      for (int x = 0; x < frame->width; ++x) sum += frame->data[0][y * frame->linesize[0] + x];
    const double mean = sum / (frame->width * frame->height);
    width = frame->width;
    height = frame->height;
    av_frame_unref(frame);
    return mean;
  }
  int width = 0, height = 0;
};

// The mean luma of a BGR picture, as BT.601 limited range (what libswscale makes).
double luma_of(const sim::Image& im) {
  double sum = 0;
  for (std::size_t i = 0; i < im.bgr.size(); i += 3)
    sum += 16 + (65.481 * im.bgr[i + 2] + 128.553 * im.bgr[i + 1] + 24.966 * im.bgr[i]) / 255.0;
  return sum / (im.width * im.height);
}

// A UDP socket bound to `address` (a port of the kernel's choosing unless
// `port`), with a large receive buffer; returns it and its port.
std::pair<int, int> bound_udp(const char* address, int port = 0) {
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  REQUIRE(fd >= 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  REQUIRE(::inet_pton(AF_INET, address, &a.sin_addr) == 1);
  REQUIRE(::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0);
  socklen_t n = sizeof a;
  REQUIRE(::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &n) == 0);
  const int big = 4 << 20;
  ::setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &big, sizeof big);
  return {fd, static_cast<int>(ntohs(a.sin_port))};
}

// Every datagram that arrives until none has for 500 ms.
std::vector<std::vector<std::uint8_t>> read_all(int fd) {
  std::vector<std::vector<std::uint8_t>> out;
  for (;;) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 500) <= 0) break;
    std::vector<std::uint8_t> buf(65536);
    const ssize_t n = ::recv(fd, buf.data(), buf.size(), 0);
    if (n <= 0) break;
    buf.resize(static_cast<std::size_t>(n));
    out.push_back(std::move(buf));
  }
  return out;
}

}  // namespace

TEST_CASE("a VP8 frame's RTP packets: header, descriptor, marker, sizes, sequence", "[janus]") {
  RtpStream s;
  s.payload_type = 100;
  s.ssrc = 0x01020304;
  s.next_seq = 65534;  // wraps within the frame
  s.mtu = 100;
  std::vector<std::uint8_t> frame(250);
  for (std::size_t i = 0; i < frame.size(); ++i) frame[i] = static_cast<std::uint8_t>(i);
  const auto packets = packetize_vp8(s, frame, 0xA0B0C0D0);
  REQUIRE(packets.size() == 3);  // 87 + 87 + 76 payload bytes
  std::vector<std::uint8_t> joined;
  for (std::size_t k = 0; k < packets.size(); ++k) {
    const auto& p = packets[k];
    CHECK(p.size() <= s.mtu);
    CHECK(p[0] == 0x80);
    CHECK((p[1] & 0x7f) == 100);
    CHECK(((p[1] & 0x80) != 0) == (k + 1 == packets.size()));  // the marker on the last only
    const auto seq = static_cast<std::uint16_t>((p[2] << 8) | p[3]);
    CHECK(seq == static_cast<std::uint16_t>(65534 + k));
    CHECK(p[4] == 0xA0);
    CHECK(p[7] == 0xD0);
    CHECK(p[8] == 1);
    CHECK(p[11] == 4);
    CHECK(p[12] == (k == 0 ? 0x10 : 0x00));  // S on the frame's first packet
    joined.insert(joined.end(), p.begin() + 13, p.end());
  }
  CHECK(joined == frame);
  CHECK(s.next_seq == 1);
  CHECK_THROWS_AS(packetize_vp8(s, {}, 0), std::invalid_argument);
  s.mtu = 13;
  CHECK_THROWS_AS(packetize_vp8(s, frame, 0), std::invalid_argument);
}

TEST_CASE("the RTP clock is 90 kHz of Unix time, wrapping at 2^32", "[janus]") {
  CHECK(rtp_timestamp(0) == 0);
  CHECK(rtp_timestamp(1000) == 90000);
  CHECK(rtp_timestamp(1000.5) == 90045);
  const double wrap_ms = 4294967296.0 / 90.0;
  CHECK(rtp_timestamp(wrap_ms + 1000) == 90000);
}

TEST_CASE("VP8 frames decode to the picture, with keyframes every 2 s and on request", "[janus]") {
  Vp8Settings s;
  s.width = 320;
  s.height = 240;
  s.fps = 30;
  s.keyframe_every = 60;
  Vp8Encoder encoder(s);
  Decoder decoder;
  std::vector<int> key_at;
  for (int t = 0; t < 130; ++t) {
    const sim::Image im = picture(320, 240, t);
    const EncodedFrame f = encoder.encode(im, /*key=*/t == 0 || t == 100);
    REQUIRE_FALSE(f.bytes.empty());  // no lag in frames: every picture answers at once
    if (f.key) key_at.push_back(t);
    const double mean = decoder.decode(f.bytes);
    REQUIRE(mean >= 0);
    CHECK(std::abs(mean - luma_of(im)) < 4);  // within a few levels of the source
  }
  CHECK(decoder.width == 320);
  CHECK(decoder.height == 240);
  INFO("keyframes at " << nlohmann::json(key_at).dump());
  // At 0 (asked), every 60 frames after a keyframe, and at 100 (asked).
  CHECK(key_at.front() == 0);
  CHECK(std::find(key_at.begin(), key_at.end(), 100) != key_at.end());
  for (std::size_t i = 1; i < key_at.size(); ++i) CHECK(key_at[i] - key_at[i - 1] <= 60);
  CHECK_THROWS_AS(encoder.encode(picture(100, 100, 0), false), EncoderError);
}

TEST_CASE("the sender's datagrams on loopback: RTP that decodes, and one frame message each",
          "[janus]") {
  // Two UDP sockets on loopback stand in for Janus's video and data ports.
  const auto [video_fd, video_port] = bound_udp("127.0.0.1");
  const auto [data_fd, data_port] = bound_udp("127.0.0.1");
  SenderSettings ss;
  ss.video_port = video_port;
  ss.data_port = data_port;
  ss.vp8.width = 320;
  ss.vp8.height = 240;
  Sender sender(ss);
  for (int t = 0; t < 10; ++t) sender.send(picture(320, 240, t), 1.7e12 + t * 33.3, t + 1);
  const auto rtp = read_all(video_fd);
  const auto data = read_all(data_fd);
  ::close(video_fd);
  ::close(data_fd);
  // Reassembled by timestamp (the marker closes a frame), each decodes.
  Decoder decoder;
  std::vector<std::uint8_t> frame;
  std::vector<std::uint32_t> stamps;
  int decoded = 0;
  for (const auto& p : rtp) {
    REQUIRE(p.size() > 13);
    frame.insert(frame.end(), p.begin() + 13, p.end());
    if ((p[1] & 0x80) != 0) {
      stamps.push_back((std::uint32_t{p[4]} << 24) | (p[5] << 16) | (p[6] << 8) | p[7]);
      if (decoder.decode(frame) >= 0) ++decoded;
      frame.clear();
    }
  }
  CHECK(decoded == 10);
  REQUIRE(data.size() == 10);
  for (std::size_t i = 0; i < data.size(); ++i) {
    const auto m = nlohmann::json::parse(std::string(data[i].begin(), data[i].end()));
    CHECK(m["type"] == "frame");
    CHECK(m["seq"] == i + 1);
    CHECK(m["rtp"] == stamps[i]);  // the message names its frame's RTP timestamp
    CHECK(m["rtp"] == rtp_timestamp(m["drawn_unix_ms"].get<double>()));
  }
  const SenderStats st = sender.stats();
  CHECK(st.frames == 10);
  CHECK(st.keyframes >= 1);
  CHECK(st.packets == rtp.size());
  CHECK(st.send_errors == 0);
}

TEST_CASE("relays get every datagram of the one encode, on the same ports", "[janus]") {
  // Our Janus on 127.0.0.1, a relay on 127.0.0.2 (loopback too), the same ports.
  const auto [video_fd, video_port] = bound_udp("127.0.0.1");
  const auto [data_fd, data_port] = bound_udp("127.0.0.1");
  const int relay_video_fd = bound_udp("127.0.0.2", video_port).first;
  const int relay_data_fd = bound_udp("127.0.0.2", data_port).first;
  const int relay_rtcp_fd = bound_udp("127.0.0.2", video_port + 1).first;
  SenderSettings ss;
  ss.video_port = video_port;
  ss.data_port = data_port;
  ss.relays = {"127.0.0.2"};
  ss.vp8.width = 320;
  ss.vp8.height = 240;
  Sender sender(ss);
  for (int t = 0; t < 5; ++t) sender.send(picture(320, 240, t), 1.7e12 + t * 33.3, t + 1);
  const auto rtp = read_all(video_fd), relay_rtp = read_all(relay_video_fd);
  const auto data = read_all(data_fd), relay_data = read_all(relay_data_fd);
  const auto relay_reports = read_all(relay_rtcp_fd);
  for (const int fd : {video_fd, data_fd, relay_video_fd, relay_data_fd, relay_rtcp_fd})
    ::close(fd);
  REQUIRE(!rtp.empty());
  CHECK(relay_rtp == rtp);  // the same packets, in the same order
  CHECK(data.size() == 5);
  CHECK(relay_data == data);
  CHECK(relay_reports.size() == 1);  // the first frame's sender report
  const SenderStats st = sender.stats();
  CHECK(st.frames == 5);            // one encode per frame, whatever the hosts
  CHECK(st.packets == rtp.size());  // the stream's count, not the hosts'
  CHECK(st.send_errors == 0);
  // A relay that is not an IPv4 address is refused at once.
  ss.relays = {"relay.example.org"};
  CHECK_THROWS_WITH(Sender(ss), Catch::Contains("not an IPv4 address"));
}

TEST_CASE("a sender report says when, and a viewer's PLI or FIR asks for a keyframe", "[janus]") {
  const auto sr = sender_report(0x11223344, 1500, 135000, 7, 700);
  REQUIRE(sr.size() == 28);
  CHECK(sr[0] == 0x80);
  CHECK(sr[1] == 200);
  CHECK(((sr[2] << 8) | sr[3]) == 6);
  const std::uint32_t ntp_s = (std::uint32_t{sr[8]} << 24) | (sr[9] << 16) | (sr[10] << 8) | sr[11];
  CHECK(ntp_s == 2208988801U);  // 1.5 s after the Unix epoch, in NTP seconds
  CHECK(sr[12] == 0x80);        // and half a second: the fraction's top bit
  CHECK(sr[19] == (135000 & 0xff));
  CHECK(sr[23] == 7);
  // A receiver report (201, 8 bytes) then a PLI (206, FMT 1, 12 bytes): asks.
  std::vector<std::uint8_t> compound = {0x80, 201, 0, 1, 0, 0, 0, 1, 0x81, 206,
                                        0,    2,   0, 0, 0, 1, 0, 0, 0,    2};
  CHECK(asks_keyframe(compound));
  compound[8] = 0x84;  // FIR
  CHECK(asks_keyframe(compound));
  compound[8] = 0x8f;  // REMB (application layer feedback): no
  CHECK_FALSE(asks_keyframe(compound));
  CHECK_FALSE(asks_keyframe(std::vector<std::uint8_t>{0x81, 206, 0, 9}));  // longer than sent
  CHECK_FALSE(asks_keyframe(std::vector<std::uint8_t>{0x41, 206, 0, 0}));  // not version 2
  CHECK_FALSE(asks_keyframe({}));
}
