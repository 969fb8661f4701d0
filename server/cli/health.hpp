// GET /api/health: the live server's counters as one JSON document (docs/SERVER.md
// lists them): the run, connections, votes and their latency, the control
// loop, the video, the store, the refusals, and the study, the dashboard and
// the recruiting loop when there are.
#pragma once

#include <string>

#include "server/base/config.hpp"
#include "server/live/counters.hpp"
#include "server/live/live_run.hpp"
#include "server/live/video.hpp"
#include "server/store/store.hpp"

namespace crowddrone::server {

class Listener;
namespace admin {
class Dashboard;
}
namespace study {
class Lobby;
}
namespace mturk {
class Recruiter;
}

/// What the health document reads; the pointers are null for what this
/// server does not have (yet: the listener is made after the router).
struct HealthSources {
  const Config& config;
  LiveRun& run;
  Store& store;
  FrameHub& frames;
  VideoPipeline& video;
  ServerCounters& counters;
  bool studying;
  Listener* http;
  admin::Dashboard* dashboard;
  study::Lobby* lobby;
  mturk::Recruiter* recruiter;
};

std::string health_json(const HealthSources& s);

}  // namespace crowddrone::server
