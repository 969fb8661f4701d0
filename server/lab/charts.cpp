#include "server/lab/charts.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <opencv2/imgproc.hpp>
#include <set>

namespace crowddrone::server {

namespace {

const cv::Scalar series_colours[] = {{180, 119, 31},  {14, 127, 255},  {44, 160, 44},
                                     {40, 39, 214},   {189, 103, 148}, {75, 86, 140},
                                     {194, 119, 227}, {127, 127, 127}};

Image to_image(const cv::Mat& m) {
  Image im;
  im.width = m.cols;
  im.height = m.rows;
  im.bgr.assign(m.data, m.data + m.total() * 3);
  return im;
}

void text(cv::Mat& m, const std::string& s, cv::Point p, double scale = 0.45,
          const cv::Scalar& c = {30, 30, 30}) {
  cv::putText(m, s, p, cv::FONT_HERSHEY_SIMPLEX, scale, c, 1, cv::LINE_AA);
}

std::string fmt(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf,
                std::abs(v) >= 100  ? "%.0f"
                : std::abs(v) >= 10 ? "%.1f"
                                    : "%.2f",
                v);
  return buf;
}

// A "nice" axis maximum at or above v.
double nice_max(double v) {
  if (v <= 0) return 1;
  const double p = std::pow(10, std::floor(std::log10(v)));
  for (double k : {1.0, 2.0, 2.5, 5.0, 10.0})
    if (k * p >= v) return k * p;
  return 10 * p;
}

}  // namespace

Image bar_chart(const std::string& title, const std::string& unit, const std::vector<Bar>& bars) {
  std::vector<std::string> groups, series;
  for (const Bar& b : bars) {
    if (std::find(groups.begin(), groups.end(), b.group) == groups.end()) groups.push_back(b.group);
    if (std::find(series.begin(), series.end(), b.series) == series.end())
      series.push_back(b.series);
  }
  const int W = 760, H = 440, left = 70, right = 20, top = 50, bottom = 80;
  cv::Mat m(H, W, CV_8UC3, cv::Scalar(255, 255, 255));
  text(m, title, {left, 28}, 0.6);
  double top_value = 0;
  for (const Bar& b : bars) top_value = std::max(top_value, b.value + b.ci95_half);
  const double ymax = nice_max(top_value * 1.05);
  const int plot_h = H - top - bottom, plot_w = W - left - right;
  auto y_of = [&](double v) { return top + plot_h - static_cast<int>(v / ymax * plot_h); };
  for (int i = 0; i <= 5; ++i) {
    const double v = ymax * i / 5;
    cv::line(m, {left, y_of(v)}, {W - right, y_of(v)}, cv::Scalar(225, 225, 225), 1);
    text(m, fmt(v), {8, y_of(v) + 4}, 0.4);
  }
  text(m, unit, {8, top - 10}, 0.4);
  const int group_w = groups.empty() ? plot_w : plot_w / static_cast<int>(groups.size());
  const int bar_w = std::max(6, (group_w - 30) / std::max<int>(1, static_cast<int>(series.size())));
  for (std::size_t g = 0; g < groups.size(); ++g) {
    const int gx = left + static_cast<int>(g) * group_w + 15;
    text(m, groups[g], {gx, H - bottom + 22}, 0.45);
    for (const Bar& b : bars) {
      if (b.group != groups[g] || !std::isfinite(b.value)) continue;
      const auto s = static_cast<std::size_t>(std::find(series.begin(), series.end(), b.series) -
                                              series.begin());
      const int x = gx + static_cast<int>(s) * bar_w;
      cv::rectangle(m, {x + 2, y_of(b.value)}, {x + bar_w - 2, y_of(0)}, series_colours[s % 8],
                    cv::FILLED);
      if (b.ci95_half > 0) {
        const int cx = x + bar_w / 2;
        cv::line(m, {cx, y_of(b.value - b.ci95_half)}, {cx, y_of(b.value + b.ci95_half)},
                 cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
        for (double v : {b.value - b.ci95_half, b.value + b.ci95_half})
          cv::line(m, {cx - 4, y_of(std::max(0.0, v))}, {cx + 4, y_of(std::max(0.0, v))},
                   cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
      }
    }
  }
  cv::line(m, {left, y_of(0)}, {W - right, y_of(0)}, cv::Scalar(60, 60, 60), 1);
  for (std::size_t s = 0; s < series.size(); ++s) {  // legend
    const int x = left + static_cast<int>(s) * 125, y = H - 28;
    cv::rectangle(m, {x, y - 10}, {x + 14, y + 2}, series_colours[s % 8], cv::FILLED);
    text(m, series[s], {x + 18, y}, 0.42);
  }
  return to_image(m);
}

Image line_chart(const std::string& title, const std::string& x_label, const std::string& y_label,
                 const std::vector<Line>& lines) {
  const int W = 760, H = 440, left = 70, right = 20, top = 50, bottom = 80;
  cv::Mat m(H, W, CV_8UC3, cv::Scalar(255, 255, 255));
  text(m, title, {left, 28}, 0.6);
  double xmax = 0, ymax = 0;
  for (const Line& l : lines)
    for (auto [x, y] : l.points) {
      if (std::isfinite(x)) xmax = std::max(xmax, x);
      if (std::isfinite(y)) ymax = std::max(ymax, y);
    }
  xmax = xmax > 0 ? xmax : 1;
  ymax = nice_max(ymax * 1.05);
  const int plot_h = H - top - bottom, plot_w = W - left - right;
  auto px = [&](double x, double y) {
    return cv::Point(left + static_cast<int>(x / xmax * plot_w),
                     top + plot_h - static_cast<int>(y / ymax * plot_h));
  };
  for (int i = 0; i <= 5; ++i) {
    cv::line(m, px(0, ymax * i / 5), px(xmax, ymax * i / 5), cv::Scalar(225, 225, 225), 1);
    text(m, fmt(ymax * i / 5), {8, px(0, ymax * i / 5).y + 4}, 0.4);
    text(m, fmt(xmax * i / 5), {px(xmax * i / 5, 0).x - 10, H - bottom + 18}, 0.4);
  }
  text(m, x_label, {W / 2 - 60, H - bottom + 40}, 0.45);
  text(m, y_label, {8, top - 10}, 0.4);
  for (std::size_t s = 0; s < lines.size(); ++s) {
    const Line& l = lines[s];
    for (std::size_t i = 0; i < l.points.size(); ++i) {
      const auto [x, y] = l.points[i];
      if (!std::isfinite(y)) continue;
      cv::circle(m, px(x, y), 4, series_colours[s % 8], cv::FILLED, cv::LINE_AA);
      if (i > 0 && std::isfinite(l.points[i - 1].second))
        cv::line(m, px(l.points[i - 1].first, l.points[i - 1].second), px(x, y),
                 series_colours[s % 8], 2, cv::LINE_AA);
    }
    const int lx = left + static_cast<int>(s) * 125, ly = H - 22;
    cv::rectangle(m, {lx, ly - 10}, {lx + 14, ly + 2}, series_colours[s % 8], cv::FILLED);
    text(m, l.series, {lx + 18, ly}, 0.42);
  }
  return to_image(m);
}

Image timeline(const std::string& title, std::span<const sim::VoteRecord> votes,
               std::span<const sim::DecisionRecord> decisions, double t0, double t1,
               double mark_t) {
  std::set<agg::MemberId> members;
  for (const sim::VoteRecord& v : votes)
    if (v.t_s >= t0 && v.t_s <= t1) members.insert(v.member);
  const int rows = static_cast<int>(members.size()) + 1;
  const int W = 900, left = 110, right = 20, top = 50, row_h = 28;
  const int H = top + rows * row_h + 60;
  cv::Mat m(H, W, CV_8UC3, cv::Scalar(255, 255, 255));
  text(m, title, {left, 28}, 0.6);
  auto x_of = [&](double t) {
    return left + static_cast<int>((t - t0) / (t1 - t0) * (W - left - right));
  };
  auto arrow = [&](int x, int y, int linear, int angular, const cv::Scalar& c) {
    // A small arrow for the action: up, down, left, right (and diagonals for Borda).
    const cv::Point from(x, y), to(x - 8 * angular, y - 8 * linear);
    if (linear == 0 && angular == 0)
      cv::circle(m, from, 3, c, 1, cv::LINE_AA);
    else
      cv::arrowedLine(m, from, to, c, 2, cv::LINE_AA, 0, 0.5);
  };
  int r = 0;
  for (agg::MemberId id : members) {
    const int y = top + r * row_h + row_h / 2;
    text(m, "member " + std::to_string(id), {10, y + 4}, 0.42);
    cv::line(m, {left, y}, {W - right, y}, cv::Scalar(235, 235, 235), 1);
    for (const sim::VoteRecord& v : votes) {
      if (v.member != id || v.t_s < t0 || v.t_s > t1) continue;
      const agg::Decision d = agg::decision_of(v.action);
      arrow(x_of(v.t_s), y, d.linear, d.angular, series_colours[r % 8]);
    }
    ++r;
  }
  const int y = top + r * row_h + row_h / 2;
  text(m, "decision", {10, y + 4}, 0.45, {0, 0, 0});
  cv::line(m, {left, y}, {W - right, y}, cv::Scalar(200, 200, 200), 1);
  for (const sim::DecisionRecord& d : decisions)
    if (d.t_s >= t0 && d.t_s <= t1)
      arrow(x_of(d.t_s), y, d.decision.linear, d.decision.angular, {0, 0, 0});
  const int mx = x_of(mark_t);
  cv::line(m, {mx, top - 5}, {mx, y + row_h / 2}, cv::Scalar(40, 40, 220), 2);
  text(m, "wall appears", {mx + 4, top - 8}, 0.42, {40, 40, 220});
  for (double t = mark_t + std::ceil(t0 - mark_t); t <= t1; t += 1)
    text(m, fmt(t - mark_t) + " s", {x_of(t) - 12, H - 25}, 0.38);
  return to_image(m);
}

}  // namespace crowddrone::server
