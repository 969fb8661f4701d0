#include "server/janus/vp8_encoder.hpp"

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavutil/error.h>
#include <libavutil/frame.h>
#include <libavutil/opt.h>
#include <libswscale/swscale.h>
}

#include <string>

namespace crowddrone::server::janus {

namespace {

std::string av_error(int code) {
  char text[AV_ERROR_MAX_STRING_SIZE] = {};
  av_strerror(code, text, sizeof text);
  return text;
}

}  // namespace

struct Vp8Encoder::Impl {
  Vp8Settings settings;
  AVCodecContext* codec = nullptr;
  AVFrame* frame = nullptr;
  AVPacket* packet = nullptr;
  SwsContext* scale = nullptr;
  std::int64_t pts = 0;

  ~Impl() {
    sws_freeContext(scale);
    av_packet_free(&packet);
    av_frame_free(&frame);
    avcodec_free_context(&codec);
  }
};

Vp8Encoder::Vp8Encoder(const Vp8Settings& s) : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.settings = s;
  const AVCodec* vp8 = avcodec_find_encoder_by_name("libvpx");
  if (vp8 == nullptr) vp8 = avcodec_find_encoder(AV_CODEC_ID_VP8);
  if (vp8 == nullptr) throw EncoderError("video: this FFmpeg has no VP8 encoder (libvpx)");
  m.codec = avcodec_alloc_context3(vp8);
  m.frame = av_frame_alloc();
  m.packet = av_packet_alloc();
  if (m.codec == nullptr || m.frame == nullptr || m.packet == nullptr)
    throw EncoderError("video: out of memory for the VP8 encoder");
  m.codec->width = s.width;
  m.codec->height = s.height;
  m.codec->pix_fmt = AV_PIX_FMT_YUV420P;
  m.codec->time_base = AVRational{1, s.fps};
  m.codec->framerate = AVRational{s.fps, 1};
  m.codec->bit_rate = static_cast<std::int64_t>(s.bitrate_kbps) * 1000;
  m.codec->gop_size = s.keyframe_every;
  m.codec->max_b_frames = 0;
  m.codec->thread_count = 1;
  AVDictionary* options = nullptr;
  av_dict_set(&options, "deadline", "realtime", 0);
  av_dict_set(&options, "cpu-used", "8", 0);
  av_dict_set(&options, "lag-in-frames", "0", 0);
  av_dict_set(&options, "error-resilient", "1", 0);
  const int opened = avcodec_open2(m.codec, vp8, &options);
  av_dict_free(&options);
  if (opened < 0)
    throw EncoderError("video: the VP8 encoder refused its settings: " + av_error(opened));
  m.frame->format = AV_PIX_FMT_YUV420P;
  m.frame->width = s.width;
  m.frame->height = s.height;
  if (const int e = av_frame_get_buffer(m.frame, 0); e < 0)
    throw EncoderError("video: no frame buffer: " + av_error(e));
  m.scale = sws_getContext(s.width, s.height, AV_PIX_FMT_BGR24, s.width, s.height,
                           AV_PIX_FMT_YUV420P, SWS_BILINEAR, nullptr, nullptr, nullptr);
  if (m.scale == nullptr) throw EncoderError("video: libswscale cannot convert BGR to YUV 4:2:0");
}

Vp8Encoder::~Vp8Encoder() = default;

EncodedFrame Vp8Encoder::encode(const sim::Image& picture, bool key) {
  Impl& m = *impl_;
  if (picture.width != m.settings.width || picture.height != m.settings.height ||
      picture.bgr.size() != static_cast<std::size_t>(picture.width) * picture.height * 3)
    throw EncoderError("video: a picture of " + std::to_string(picture.width) + "x" +
                       std::to_string(picture.height) + " for an encoder of " +
                       std::to_string(m.settings.width) + "x" + std::to_string(m.settings.height));
  if (const int e = av_frame_make_writable(m.frame); e < 0)
    throw EncoderError("video: the frame is not writable: " + av_error(e));
  const std::uint8_t* source[1] = {picture.bgr.data()};
  const int stride[1] = {picture.width * 3};
  sws_scale(m.scale, source, stride, 0, picture.height, m.frame->data, m.frame->linesize);
  m.frame->pts = m.pts++;
  m.frame->pict_type = key ? AV_PICTURE_TYPE_I : AV_PICTURE_TYPE_NONE;
  if (const int e = avcodec_send_frame(m.codec, m.frame); e < 0)
    throw EncoderError("video: the VP8 encoder took no frame: " + av_error(e));
  EncodedFrame out;
  for (;;) {
    const int e = avcodec_receive_packet(m.codec, m.packet);
    if (e == AVERROR(EAGAIN) || e == AVERROR_EOF) break;
    if (e < 0) throw EncoderError("video: the VP8 encoder failed: " + av_error(e));
    out.bytes.insert(out.bytes.end(), m.packet->data, m.packet->data + m.packet->size);
    out.key = out.key || (m.packet->flags & AV_PKT_FLAG_KEY) != 0;
    av_packet_unref(m.packet);
  }
  return out;
}

}  // namespace crowddrone::server::janus
