// Charts for the evaluation report, drawn with OpenCV: grouped bar charts
// with 95% confidence whiskers (the paper's Figure 3) and a per-member
// timeline of votes and decisions around an event (its Figure 4).
#pragma once

#include <optional>
#include <span>
#include <string>
#include <vector>

#include "sim/render.hpp"
#include "sim/run_records.hpp"

namespace crowddrone::server {

using sim::Image;

struct Bar {
  std::string group;   ///< one cluster per group (a scenario)
  std::string series;  ///< one colour per series (an aggregator)
  double value = 0;
  double ci95_half = 0;
};

/// A grouped bar chart; empty values are skipped. Throws nothing.
Image bar_chart(const std::string& title, const std::string& unit, const std::vector<Bar>& bars);

struct Line {
  std::string series;
  std::vector<std::pair<double, double>> points;  ///< x, y
};
/// A line chart with optional whiskers per point (sweeps).
Image line_chart(const std::string& title, const std::string& x_label, const std::string& y_label,
                 const std::vector<Line>& lines);

/// Votes per member (one row each) and the decisions, from t0 to t1, with a
/// marker at `mark_t` (a wall appearing).
Image timeline(const std::string& title, std::span<const sim::VoteRecord> votes,
               std::span<const sim::DecisionRecord> decisions, double t0, double t1, double mark_t);

}  // namespace crowddrone::server
