// A small SVG chart writer for the bench: a grid of panels, each a log-log scatter of curves (one
// per knob) with point labels, the Pareto front marked, and named call-outs. No dependencies.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <string>
#include <vector>

namespace surlens::bench::svg {

struct Point {
    double x = 0, y = 0;
    std::string label;  // drawn next to the point (short); empty: no text
    std::string hover;  // the point's tooltip (an SVG <title>); empty: none
};

struct Series {
    std::string name;    // legend entry
    std::string colour;  // "#rrggbb"
    std::vector<Point> points;
    bool connect = true;  // polyline through the points in order
};

struct Callout {
    Point at;
    std::string text;
    std::string colour;
};

struct Panel {
    std::string title;
    std::string subtitle;
    std::vector<Series> series;
    std::vector<Point> front;  // Pareto front (drawn as a dashed staircase, points ringed)
    std::vector<Callout> callouts;
};

struct Chart {
    std::string title;
    std::vector<std::string> notes;  // lines under the title
    std::string x_label, y_label, y2_label;
    std::vector<Panel> panels;
    int columns = 3;
    int panel_width = 440, panel_height = 320;
    // Optional right-hand axis: a label for a left-axis value (e.g. PSNR for an RMSE).
    std::string (*y2_of)(double) = nullptr;
};

inline std::string Esc(const std::string& s) {
    std::string o;
    for (char c : s) {
        if (c == '&')
            o += "&amp;";
        else if (c == '<')
            o += "&lt;";
        else if (c == '>')
            o += "&gt;";
        else if (c == '"')
            o += "&quot;";
        else
            o += c;
    }
    return o;
}

inline std::string Num(double v) {
    char b[32];
    std::snprintf(b, sizeof b, "%.1f", v);
    return b;
}

// "1", "2", "5" x 10^k ticks within [lo, hi]; when the range is under a decade, also 1.5, 3, 7.
inline std::vector<double> LogTicks(double lo, double hi) {
    std::vector<double> t;
    const double mant_a[] = {1, 2, 5};
    const double mant_b[] = {1, 1.5, 2, 3, 5, 7};
    const bool fine = hi / lo < 12;
    for (int e = static_cast<int>(std::floor(std::log10(lo))) - 1;
         e <= static_cast<int>(std::ceil(std::log10(hi))); ++e) {
        const double p = std::pow(10.0, e);
        if (fine) {
            for (double m : mant_b)
                if (m * p >= lo * 0.999 && m * p <= hi * 1.001) t.push_back(m * p);
        } else {
            for (double m : mant_a)
                if (m * p >= lo * 0.999 && m * p <= hi * 1.001) t.push_back(m * p);
        }
    }
    return t;
}

inline std::string TickText(double v) {
    char b[32];
    if (v >= 100 || v == std::floor(v))
        std::snprintf(b, sizeof b, "%.0f", v);
    else if (v >= 1)
        std::snprintf(b, sizeof b, "%.1f", v);
    else if (v >= 0.01)
        std::snprintf(b, sizeof b, "%.2g", v);
    else
        std::snprintf(b, sizeof b, "%.0e", v);
    return b;
}

inline std::string Render(const Chart& c) {
    const int cols = std::max(1, std::min<int>(c.columns, static_cast<int>(c.panels.size())));
    const int rows = (static_cast<int>(c.panels.size()) + cols - 1) / cols;
    // Legend: every series name once, in order of first appearance.
    std::vector<std::pair<std::string, std::string>> legend;
    for (const auto& p : c.panels)
        for (const auto& s : p.series) {
            bool seen = false;
            for (const auto& l : legend) seen = seen || l.first == s.name;
            if (!seen) legend.emplace_back(s.name, s.colour);
        }
    const int W = cols * c.panel_width + 20;
    std::string o;  // the body; the <svg> element with the final height goes in front at the end
    o += "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
    o += "<text x=\"10\" y=\"24\" font-size=\"17\" font-weight=\"bold\">" + Esc(c.title) +
         "</text>\n";
    int y = 44;
    for (const auto& n : c.notes) {
        o += "<text x=\"10\" y=\"" + std::to_string(y) + "\" font-size=\"12\" fill=\"#333\">" +
             Esc(n) + "</text>\n";
        y += 16;
    }
    // Legend rows, wrapped at the chart's width.
    double lx = 10;
    double ly = y + 6;
    auto room = [&](double need) {
        if (lx + need > W - 10) {
            lx = 10;
            ly += 18;
        }
    };
    for (const auto& l : legend) {
        const double need = 30 + 7.0 * static_cast<double>(l.first.size());
        room(need);
        o += "<line x1=\"" + Num(lx) + "\" y1=\"" + Num(ly) + "\" x2=\"" + Num(lx + 18) +
             "\" y2=\"" + Num(ly) + "\" stroke=\"" + l.second + "\" stroke-width=\"2.5\"/>";
        o += "<circle cx=\"" + Num(lx + 9) + "\" cy=\"" + Num(ly) + "\" r=\"3.5\" fill=\"" +
             l.second + "\"/>";
        o += "<text x=\"" + Num(lx + 22) + "\" y=\"" + Num(ly + 4) + "\" font-size=\"12\">" +
             Esc(l.first) + "</text>\n";
        lx += need;
    }
    const std::string pareto = "Pareto front (no other setting is both faster and more accurate)";
    room(50 + 6.5 * static_cast<double>(pareto.size()));
    o += "<circle cx=\"" + Num(lx + 9) + "\" cy=\"" + Num(ly) +
         "\" r=\"6\" fill=\"none\" stroke=\"black\" stroke-width=\"1.5\"/>";
    o += "<line x1=\"" + Num(lx + 18) + "\" y1=\"" + Num(ly) + "\" x2=\"" + Num(lx + 40) +
         "\" y2=\"" + Num(ly) + "\" stroke=\"black\" stroke-dasharray=\"4 3\"/>";
    o += "<text x=\"" + Num(lx + 44) + "\" y=\"" + Num(ly + 4) + "\" font-size=\"12\">" + pareto +
         "</text>\n";
    const int header = static_cast<int>(ly) + 22;
    const int H = header + rows * c.panel_height + 10;
    for (std::size_t pi = 0; pi < c.panels.size(); ++pi) {
        const Panel& p = c.panels[pi];
        const double ox =
            10 + static_cast<double>(pi % static_cast<std::size_t>(cols)) * c.panel_width;
        const double oy =
            header + static_cast<double>(pi / static_cast<std::size_t>(cols)) * c.panel_height;
        const double L = ox + 58, R = ox + c.panel_width - (c.y2_of ? 48 : 16);
        const double T = oy + 40, B = oy + c.panel_height - 42;
        double xmin = std::numeric_limits<double>::infinity(), xmax = 0, ymin = xmin, ymax = 0;
        for (const auto& s : p.series)
            for (const auto& q : s.points) {
                if (!(q.x > 0) || !(q.y > 0)) continue;
                xmin = std::min(xmin, q.x);
                xmax = std::max(xmax, q.x);
                ymin = std::min(ymin, q.y);
                ymax = std::max(ymax, q.y);
            }
        if (!(xmax > 0)) continue;
        xmin /= 1.25;
        xmax *= 1.25;
        ymin /= 1.4;
        ymax *= 1.4;
        if (xmax / xmin < 3) {
            const double m = std::sqrt(xmax * xmin);
            xmin = m / 1.8;
            xmax = m * 1.8;
        }
        if (ymax / ymin < 3) {
            const double m = std::sqrt(ymax * ymin);
            ymin = m / 1.8;
            ymax = m * 1.8;
        }
        auto X = [&](double v) {
            return L + (std::log(v) - std::log(xmin)) / (std::log(xmax) - std::log(xmin)) * (R - L);
        };
        auto Y = [&](double v) {
            return B - (std::log(v) - std::log(ymin)) / (std::log(ymax) - std::log(ymin)) * (B - T);
        };
        o += "<g>\n<text x=\"" + Num(ox + 8) + "\" y=\"" + Num(oy + 16) +
             "\" font-size=\"13\" font-weight=\"bold\">" + Esc(p.title) + "</text>\n";
        o += "<text x=\"" + Num(ox + 8) + "\" y=\"" + Num(oy + 31) +
             "\" font-size=\"10.5\" fill=\"#444\">" + Esc(p.subtitle) + "</text>\n";
        o += "<rect x=\"" + Num(L) + "\" y=\"" + Num(T) + "\" width=\"" + Num(R - L) +
             "\" height=\"" + Num(B - T) + "\" fill=\"#fafafa\" stroke=\"#888\"/>\n";
        for (double t : LogTicks(xmin, xmax)) {
            o += "<line x1=\"" + Num(X(t)) + "\" y1=\"" + Num(T) + "\" x2=\"" + Num(X(t)) +
                 "\" y2=\"" + Num(B) + "\" stroke=\"#e2e2e2\"/>";
            o += "<text x=\"" + Num(X(t)) + "\" y=\"" + Num(B + 13) +
                 "\" font-size=\"10\" text-anchor=\"middle\">" + TickText(t) + "</text>\n";
        }
        for (double t : LogTicks(ymin, ymax)) {
            o += "<line x1=\"" + Num(L) + "\" y1=\"" + Num(Y(t)) + "\" x2=\"" + Num(R) +
                 "\" y2=\"" + Num(Y(t)) + "\" stroke=\"#e2e2e2\"/>";
            o += "<text x=\"" + Num(L - 4) + "\" y=\"" + Num(Y(t) + 3.5) +
                 "\" font-size=\"10\" text-anchor=\"end\">" + TickText(t) + "</text>\n";
            if (c.y2_of) {
                o += "<text x=\"" + Num(R + 4) + "\" y=\"" + Num(Y(t) + 3.5) +
                     "\" font-size=\"10\" fill=\"#666\">" + Esc(c.y2_of(t)) + "</text>\n";
            }
        }
        o += "<text x=\"" + Num((L + R) / 2) + "\" y=\"" + Num(B + 28) +
             "\" font-size=\"11\" text-anchor=\"middle\">" + Esc(c.x_label) + "</text>\n";
        o += "<text transform=\"translate(" + Num(ox + 14) + "," + Num((T + B) / 2) +
             ") rotate(-90)\" font-size=\"11\" text-anchor=\"middle\">" + Esc(c.y_label) +
             "</text>\n";
        if (c.y2_of && !c.y2_label.empty()) {
            o += "<text transform=\"translate(" + Num(R + 40) + "," + Num((T + B) / 2) +
                 ") rotate(90)\" font-size=\"11\" text-anchor=\"middle\" fill=\"#666\">" +
                 Esc(c.y2_label) + "</text>\n";
        }
        auto clampy = [&](double v) { return std::clamp(v, ymin, ymax); };
        // Pareto front: staircase (a point is only as good as the best one at or left of it).
        if (!p.front.empty()) {
            std::vector<Point> f = p.front;
            std::sort(f.begin(), f.end(), [](const Point& a, const Point& b) { return a.x < b.x; });
            std::string d = "M" + Num(X(f[0].x)) + " " + Num(Y(clampy(f[0].y)));
            for (std::size_t i = 1; i < f.size(); ++i) {
                d += " H" + Num(X(f[i].x)) + " V" + Num(Y(clampy(f[i].y)));
            }
            o += "<path d=\"" + d +
                 "\" fill=\"none\" stroke=\"black\" stroke-width=\"1.2\" stroke-dasharray=\"4 "
                 "3\"/>\n";
        }
        // Labels placed so far in this panel: one that would sit on top of another is left to
        // its point's tooltip.
        std::vector<std::pair<double, double>> placed;
        auto free_at = [&placed](double at_x, double at_y) {
            for (const auto& [px, py] : placed) {
                if (std::abs(px - at_x) < 22 && std::abs(py - at_y) < 9) return false;
            }
            placed.emplace_back(at_x, at_y);
            return true;
        };
        for (const auto& s : p.series) {
            if (s.connect && s.points.size() > 1) {
                std::string pts;
                for (const auto& q : s.points) pts += Num(X(q.x)) + "," + Num(Y(clampy(q.y))) + " ";
                o += "<polyline points=\"" + pts + "\" fill=\"none\" stroke=\"" + s.colour +
                     "\" stroke-width=\"1.6\" stroke-opacity=\"0.8\"/>\n";
            }
            for (const auto& q : s.points) {
                o += "<circle cx=\"" + Num(X(q.x)) + "\" cy=\"" + Num(Y(clampy(q.y))) +
                     "\" r=\"3.2\" fill=\"" + s.colour + "\"" +
                     (q.hover.empty() ? "/>" : "><title>" + Esc(q.hover) + "</title></circle>");
                if (!q.label.empty() && free_at(X(q.x), Y(clampy(q.y)))) {
                    o += "<text x=\"" + Num(X(q.x) + 4) + "\" y=\"" + Num(Y(clampy(q.y)) - 4) +
                         "\" font-size=\"8.5\" fill=\"" + s.colour + "\">" + Esc(q.label) +
                         "</text>";
                }
                o += "\n";
            }
        }
        for (const auto& q : p.front) {
            o += "<circle cx=\"" + Num(X(q.x)) + "\" cy=\"" + Num(Y(clampy(q.y))) +
                 "\" r=\"6\" fill=\"none\" stroke=\"black\" stroke-width=\"1.3\"/>\n";
        }
        for (const auto& co : p.callouts) {
            const double cx = X(co.at.x), cy = Y(clampy(co.at.y));
            o += "<path d=\"M" + Num(cx) + " " + Num(cy - 7) + " L" + Num(cx + 7) + " " + Num(cy) +
                 " L" + Num(cx) + " " + Num(cy + 7) + " L" + Num(cx - 7) + " " + Num(cy) +
                 " Z\" fill=\"none\" stroke=\"" + co.colour + "\" stroke-width=\"2\"/>";
            const bool left = cx > (L + R) / 2;
            o += "<text x=\"" + Num(left ? cx - 10 : cx + 10) + "\" y=\"" + Num(cy + 16) +
                 "\" font-size=\"11\" font-weight=\"bold\" fill=\"" + co.colour +
                 "\" text-anchor=\"" + (left ? "end" : "start") + "\">" + Esc(co.text) +
                 "</text>\n";
        }
        o += "</g>\n";
    }
    o += "</svg>\n";
    return "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" + std::to_string(W) +
           "\" height=\"" + std::to_string(H) + "\" viewBox=\"0 0 " + std::to_string(W) + " " +
           std::to_string(H) + "\" font-family=\"DejaVu Sans, Arial, sans-serif\">\n" + o;
}

}  // namespace surlens::bench::svg
