/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "spineregReport.h"
#include "itkSpineRegIO.h"

#include "itkImageFileWriter.h"
#include "itkPNGImageIO.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <iomanip>
#include <sstream>

namespace spinereg
{
RGBImage2D::Pointer
ToRGB(const FloatImage2D * image, double lowPercentile, double highPercentile, bool invert)
{
  const auto         region = image->GetBufferedRegion();
  const size_t       n = region.GetNumberOfPixels();
  const float *      p = image->GetBufferPointer();
  std::vector<float> sorted;
  sorted.reserve(n);
  for (size_t k = 0; k < n; ++k)
  {
    if (std::isfinite(p[k]))
    {
      sorted.push_back(p[k]);
    }
  }
  double lo = 0.0, hi = 1.0;
  if (!sorted.empty())
  {
    std::sort(sorted.begin(), sorted.end());
    lo = sorted[static_cast<size_t>(lowPercentile / 100.0 * (sorted.size() - 1))];
    hi = sorted[static_cast<size_t>(highPercentile / 100.0 * (sorted.size() - 1))];
  }
  if (!(hi > lo))
  {
    hi = lo + 1.0;
  }
  auto rgb = RGBImage2D::New();
  rgb->SetRegions(region);
  rgb->Allocate();
  auto * q = rgb->GetBufferPointer();
  for (size_t k = 0; k < n; ++k)
  {
    double t = std::isfinite(p[k]) ? (p[k] - lo) / (hi - lo) : 0.0;
    t = std::max(0.0, std::min(1.0, t));
    if (invert)
    {
      t = 1.0 - t;
    }
    const auto v = static_cast<unsigned char>(std::lround(255.0 * t));
    q[k].Set(v, v, v);
  }
  return rgb;
}

FloatImage2D::Pointer
GradientMagnitude(const FloatImage2D * image)
{
  const auto size = image->GetBufferedRegion().GetSize();
  auto       out = FloatImage2D::New();
  out->SetRegions(image->GetBufferedRegion());
  out->CopyInformation(image);
  out->Allocate(true);
  const float * p = image->GetBufferPointer();
  float *       q = out->GetBufferPointer();
  const long    nx = size[0], ny = size[1];
  for (long y = 1; y + 1 < ny; ++y)
  {
    for (long x = 1; x + 1 < nx; ++x)
    {
      const double gx = 0.5 * (p[y * nx + x + 1] - p[y * nx + x - 1]);
      const double gy = 0.5 * (p[(y + 1) * nx + x] - p[(y - 1) * nx + x]);
      q[y * nx + x] = static_cast<float>(std::sqrt(gx * gx + gy * gy));
    }
  }
  return out;
}

void
OverlayEdges(RGBImage2D *         rgb,
             const FloatImage2D * edges,
             double               fraction,
             unsigned char        r,
             unsigned char        g,
             unsigned char        b)
{
  const size_t  n = edges->GetBufferedRegion().GetNumberOfPixels();
  const float * e = edges->GetBufferPointer();
  float         m = 0.0f;
  for (size_t k = 0; k < n; ++k)
  {
    m = std::max(m, e[k]);
  }
  auto * q = rgb->GetBufferPointer();
  for (size_t k = 0; k < n; ++k)
  {
    if (m > 0.0f && e[k] > fraction * m)
    {
      q[k].Set(r, g, b);
    }
  }
}

void
WritePNG(const RGBImage2D * rgb, const std::string & fileName)
{
  const std::string tmp = itk::spinereg::TemporarySiblingName(fileName);
  try
  {
    auto writer = itk::ImageFileWriter<RGBImage2D>::New();
    writer->SetImageIO(itk::PNGImageIO::New());
    writer->SetInput(rgb);
    writer->SetFileName(tmp);
    writer->Update();
  }
  catch (const itk::ExceptionObject & e)
  {
    std::remove(tmp.c_str());
    itkGenericExceptionMacro(<< "cannot write \"" << fileName << "\": " << e.GetDescription());
  }
  itk::spinereg::CommitTemporaryFile(tmp, fileName);
}

RGBImage2D::Pointer
ToRGBWindow(const FloatImage2D * image, double low, double high)
{
  if (!(high > low))
  {
    high = low + 1.0;
  }
  auto rgb = RGBImage2D::New();
  rgb->SetRegions(image->GetBufferedRegion());
  rgb->Allocate();
  const float * p = image->GetBufferPointer();
  auto *        q = rgb->GetBufferPointer();
  const size_t  n = image->GetBufferedRegion().GetNumberOfPixels();
  for (size_t k = 0; k < n; ++k)
  {
    double t = std::isfinite(p[k]) ? (p[k] - low) / (high - low) : 0.0;
    t = std::max(0.0, std::min(1.0, t));
    const auto v = static_cast<unsigned char>(std::lround(255.0 * t));
    q[k].Set(v, v, v);
  }
  return rgb;
}

FloatImage2D::Pointer
ExtractSlice(const FloatImage3D * volume, unsigned int axis, itk::IndexValueType index)
{
  if (axis > 2)
  {
    itkGenericExceptionMacro(<< "ExtractSlice: axis " << axis << " is not 0, 1 or 2");
  }
  return ExtractSlice(volume, axis, index, axis == 0 ? 1 : 0, axis == 2 ? 1 : 2, axis != 2);
}

FloatImage2D::Pointer
ExtractSlice(const FloatImage3D * volume,
             unsigned int         axis,
             itk::IndexValueType  index,
             unsigned int         a0,
             unsigned int         a1,
             bool                 flip)
{
  if (axis > 2 || a0 > 2 || a1 > 2 || axis == a0 || axis == a1 || a0 == a1)
  {
    itkGenericExceptionMacro(<< "ExtractSlice: axes " << axis << ", " << a0 << ", " << a1
                             << " are not a permutation of 0, 1, 2");
  }
  const auto region = volume->GetBufferedRegion();
  const auto size = region.GetSize();
  const auto start = region.GetIndex();
  if (region.GetNumberOfPixels() == 0)
  {
    itkGenericExceptionMacro(<< "ExtractSlice: empty volume");
  }
  const itk::IndexValueType i = std::max<itk::IndexValueType>(
    0, std::min<itk::IndexValueType>(index - start[axis], static_cast<itk::IndexValueType>(size[axis]) - 1));
  auto                   out = FloatImage2D::New();
  FloatImage2D::SizeType s2 = { { size[a0], size[a1] } };
  out->SetRegions(s2);
  FloatImage2D::SpacingType sp;
  sp[0] = volume->GetSpacing()[a0];
  sp[1] = volume->GetSpacing()[a1];
  out->SetSpacing(sp);
  out->Allocate();
  const float * p = volume->GetBufferPointer();
  float *       q = out->GetBufferPointer();
  const size_t  stride[3] = { 1, size[0], size[0] * size[1] };
  for (size_t r = 0; r < size[a1]; ++r)
  {
    const size_t rr = flip ? size[a1] - 1 - r : r;
    for (size_t col = 0; col < size[a0]; ++col)
    {
      q[r * size[a0] + col] = p[i * stride[axis] + col * stride[a0] + rr * stride[a1]];
    }
  }
  return out;
}

RGBImage2D::Pointer
Magnify(const RGBImage2D * rgb, unsigned int factor)
{
  factor = std::max(1u, factor);
  const auto           size = rgb->GetBufferedRegion().GetSize();
  auto                 out = RGBImage2D::New();
  RGBImage2D::SizeType s = { { size[0] * factor, size[1] * factor } };
  out->SetRegions(s);
  out->Allocate();
  const auto * p = rgb->GetBufferPointer();
  auto *       q = out->GetBufferPointer();
  for (size_t y = 0; y < s[1]; ++y)
  {
    for (size_t x = 0; x < s[0]; ++x)
    {
      q[y * s[0] + x] = p[(y / factor) * size[0] + x / factor];
    }
  }
  return out;
}

FloatImage2D::Pointer
MaskContour(const FloatImage2D * image, double threshold)
{
  const auto size = image->GetBufferedRegion().GetSize();
  auto       out = FloatImage2D::New();
  out->SetRegions(image->GetBufferedRegion());
  out->CopyInformation(image);
  out->Allocate(true);
  const float * p = image->GetBufferPointer();
  float *       q = out->GetBufferPointer();
  const long    nx = size[0], ny = size[1];
  auto inside = [&](long x, long y) { return x >= 0 && y >= 0 && x < nx && y < ny && p[y * nx + x] > threshold; };
  for (long y = 0; y < ny; ++y)
  {
    for (long x = 0; x < nx; ++x)
    {
      if (inside(x, y) && (!inside(x - 1, y) || !inside(x + 1, y) || !inside(x, y - 1) || !inside(x, y + 1)))
      {
        q[y * nx + x] = 1.0f;
      }
    }
  }
  return out;
}

namespace
{
// Grey (the "start" bars) then the ten Tableau colours, so that ten methods get distinct bars.
const char * const svgColours[] = { "#888888", "#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e",
                                    "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#393b79" };
constexpr size_t   svgColourCount = sizeof(svgColours) / sizeof(svgColours[0]);

/** About 5 round tick values covering [lo, hi]. */
std::vector<double>
niceTicks(double lo, double hi)
{
  const double span = hi - lo > 0 ? hi - lo : 1.0;
  const double raw = span / 5.0;
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  double       step = mag;
  for (double m : { 1.0, 2.0, 5.0, 10.0 })
  {
    if (m * mag >= raw)
    {
      step = m * mag;
      break;
    }
  }
  std::vector<double> t;
  for (double v = std::ceil(lo / step - 1e-9) * step; v <= hi + 1e-9 * span; v += step)
  {
    t.push_back(std::abs(v) < 1e-12 * span ? 0.0 : v);
  }
  return t;
}

std::string
tickLabel(double v)
{
  std::ostringstream s;
  s << std::setprecision(4) << v;
  return s.str();
}

std::string
svgText(double x, double y, const std::string & text, const std::string & anchor, const std::string & extra = "")
{
  std::ostringstream s;
  s << "<text x=\"" << x << "\" y=\"" << y << "\" text-anchor=\"" << anchor << "\" font-size=\"12\"" << extra << ">"
    << HtmlEscape(text) << "</text>";
  return s.str();
}

std::string
svgLegend(const std::vector<std::string> & series, double x, double y)
{
  std::ostringstream s;
  for (size_t k = 0; k < series.size(); ++k)
  {
    s << "<rect x=\"" << x << "\" y=\"" << y + 16 * k - 9 << "\" width=\"10\" height=\"10\" fill=\""
      << svgColours[k % svgColourCount] << "\"/>" << svgText(x + 14, y + 16 * k, series[k], "start");
  }
  return s.str();
}

/** Horizontal grid lines at `ticks`, labelled left of the plot area. */
std::string
svgYGrid(const std::vector<double> & ticks, double left, double plotW, const std::function<double(double)> & yOf)
{
  std::ostringstream s;
  s << std::fixed << std::setprecision(1);
  for (double t : ticks)
  {
    s << "<line x1=\"" << left << "\" x2=\"" << left + plotW << "\" y1=\"" << yOf(t) << "\" y2=\"" << yOf(t)
      << "\" stroke=\"#ddd\"/>" << svgText(left - 6, yOf(t) + 4, tickLabel(t), "end");
  }
  return s.str();
}

/** The left and bottom axes of the plot area, the x label under it (none when
 * empty) and the y label rotated along its left side. */
std::string
svgAxes(double              left,
        double              upper,
        double              plotW,
        double              plotH,
        unsigned            height,
        const std::string & xLabel,
        const std::string & yLabel)
{
  std::ostringstream s;
  s << std::fixed << std::setprecision(1);
  s << "<line x1=\"" << left << "\" x2=\"" << left << "\" y1=\"" << upper << "\" y2=\"" << upper + plotH
    << "\" stroke=\"#000\"/><line x1=\"" << left << "\" x2=\"" << left + plotW << "\" y1=\"" << upper + plotH
    << "\" y2=\"" << upper + plotH << "\" stroke=\"#000\"/>";
  if (!xLabel.empty())
  {
    s << svgText(left + plotW / 2, height - 6.0, xLabel, "middle");
  }
  s << svgText(14,
               upper + plotH / 2,
               yLabel,
               "middle",
               " transform=\"rotate(-90 14 " + FormatNumber(upper + plotH / 2, 1) + ")\"");
  return s.str();
}
} // namespace

std::string
SvgBarChart(const std::vector<std::string> &         groups,
            const std::vector<std::string> &         series,
            const std::vector<std::vector<double>> & values,
            const std::string &                      yLabel,
            unsigned                                 width,
            unsigned                                 height)
{
  double hi = 0.0;
  for (const auto & v : values)
  {
    for (double x : v)
    {
      if (std::isfinite(x))
      {
        hi = std::max(hi, x);
      }
    }
  }
  if (!(hi > 0))
  {
    hi = 1.0;
  }
  auto ticks = niceTicks(0.0, hi);
  if (ticks.size() > 1 && ticks.back() < hi)
  {
    ticks.push_back(ticks.back() + (ticks[1] - ticks[0])); // a tick above the tallest bar
  }
  const double       top = std::max(hi, ticks.back());
  const double       left = 56, right = 190, upper = 12, bottom = 36;
  const double       plotW = width - left - right, plotH = height - upper - bottom;
  auto               yOf = [&](double v) { return upper + plotH * (1.0 - v / top); };
  std::ostringstream s;
  s << std::fixed << std::setprecision(1);
  s << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << width << "\" height=\"" << height
    << "\" font-family=\"sans-serif\">";
  s << svgYGrid(ticks, left, plotW, yOf);
  const double groupW = plotW / std::max<size_t>(1, groups.size());
  const double barW = 0.8 * groupW / std::max<size_t>(1, series.size());
  for (size_t g = 0; g < groups.size(); ++g)
  {
    for (size_t k = 0; k < series.size(); ++k)
    {
      const double v = g < values[k].size() ? values[k][g] : std::nan("");
      if (!std::isfinite(v))
      {
        continue;
      }
      const double x = left + g * groupW + 0.1 * groupW + k * barW;
      s << "<rect x=\"" << x << "\" y=\"" << yOf(v) << "\" width=\"" << std::max(1.0, barW - 1) << "\" height=\""
        << std::max(0.0, upper + plotH - yOf(v)) << "\" fill=\"" << svgColours[k % svgColourCount] << "\"><title>"
        << HtmlEscape(series[k] + " " + groups[g] + ": " + tickLabel(v)) << "</title></rect>";
    }
    s << svgText(left + (g + 0.5) * groupW, upper + plotH + 16, groups[g], "middle");
  }
  s << svgAxes(left, upper, plotW, plotH, height, "", yLabel);
  s << svgLegend(series, left + plotW + 16, upper + 12) << "</svg>";
  return s.str();
}

std::string
SvgConvergencePlot(const std::string &                            title,
                   const std::vector<std::pair<double, double>> & points,
                   const std::vector<size_t> &                    stageStarts,
                   const std::string &                            xLabel,
                   const std::string &                            yLabel,
                   unsigned                                       width,
                   unsigned                                       height)
{
  double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
  for (const auto & p : points)
  {
    if (std::isfinite(p.first) && std::isfinite(p.second))
    {
      x0 = std::min(x0, p.first);
      x1 = std::max(x1, p.first);
      y0 = std::min(y0, p.second);
      y1 = std::max(y1, p.second);
    }
  }
  if (!(x1 >= x0))
  {
    x0 = 0.0;
    x1 = 1.0;
    y0 = 0.0;
    y1 = 1.0;
  }
  // The evaluation axis starts at 0 unless the records start late (a route
  // whose earlier evaluations belong to another stage of its own).
  if (x0 > 0.0 && x0 < 0.25 * (x1 - x0))
  {
    x0 = 0.0;
  }
  if (!(x1 > x0))
  {
    x1 = x0 + 1.0;
  }
  if (!(y1 > y0))
  {
    const double h = std::max(1e-6, 0.05 * std::abs(y0));
    y0 -= h;
    y1 += h;
  }
  const double pad = 0.05 * (y1 - y0);
  y0 -= pad;
  y1 += pad;
  // Stages: [begin, end) index ranges; every stage starts at a listed index.
  std::vector<size_t> starts;
  for (size_t s : stageStarts)
  {
    if (s < points.size() && (starts.empty() || s > starts.back()))
    {
      starts.push_back(s);
    }
  }
  if (starts.empty() || starts.front() != 0)
  {
    starts.insert(starts.begin(), 0);
  }
  const double       left = 64, right = 12, upper = 28, bottom = 44;
  const double       plotW = width - left - right, plotH = height - upper - bottom;
  auto               xOf = [&](double v) { return left + plotW * (v - x0) / (x1 - x0); };
  auto               yOf = [&](double v) { return upper + plotH * (1.0 - (v - y0) / (y1 - y0)); };
  std::ostringstream s;
  s << std::fixed << std::setprecision(1);
  s << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << width << "\" height=\"" << height
    << "\" font-family=\"sans-serif\">";
  s << svgText(left + plotW / 2, 16, title, "middle", " font-weight=\"bold\"");
  s << svgYGrid(niceTicks(y0, y1), left, plotW, yOf);
  for (double t : niceTicks(x0, x1))
  {
    s << "<line x1=\"" << xOf(t) << "\" x2=\"" << xOf(t) << "\" y1=\"" << upper + plotH << "\" y2=\""
      << upper + plotH + 4 << "\" stroke=\"#000\"/>" << svgText(xOf(t), upper + plotH + 16, tickLabel(t), "middle");
  }
  for (size_t k = 0; k < starts.size(); ++k)
  {
    const size_t begin = starts[k], end = k + 1 < starts.size() ? starts[k + 1] : points.size();
    if (k > 0)
    {
      const double x = xOf(points[begin].first);
      s << "<line x1=\"" << x << "\" x2=\"" << x << "\" y1=\"" << upper << "\" y2=\"" << upper + plotH
        << "\" stroke=\"#999\" stroke-dasharray=\"4 3\"/>";
    }
    // Staircase: the best value so far holds until the next record.
    s << "<polyline fill=\"none\" stroke-width=\"2\" stroke=\"" << svgColours[(k + 1) % svgColourCount]
      << "\" points=\"";
    bool   first = true;
    double lastY = 0.0;
    for (size_t i = begin; i < end; ++i)
    {
      if (!std::isfinite(points[i].first) || !std::isfinite(points[i].second))
      {
        continue;
      }
      if (!first)
      {
        s << xOf(points[i].first) << "," << lastY << " ";
      }
      lastY = yOf(points[i].second);
      s << xOf(points[i].first) << "," << lastY << " ";
      first = false;
    }
    s << "\"><title>" << HtmlEscape(title + (starts.size() > 1 ? ", stage " + std::to_string(k + 1) : std::string()))
      << "</title></polyline>";
  }
  s << svgAxes(left, upper, plotW, plotH, height, xLabel, yLabel) << "</svg>";
  return s.str();
}

std::string
HtmlEscape(const std::string & s)
{
  std::string o;
  for (char c : s)
  {
    switch (c)
    {
      case '<':
        o += "&lt;";
        break;
      case '>':
        o += "&gt;";
        break;
      case '&':
        o += "&amp;";
        break;
      case '"':
        o += "&quot;";
        break;
      default:
        o += c;
    }
  }
  return o;
}

std::string
FormatNumber(double v, int precision)
{
  std::ostringstream s;
  s << std::setprecision(precision) << std::fixed << v;
  return s.str();
}

HtmlReport::HtmlReport(std::string title)
  : m_Title(std::move(title))
{}

void
HtmlReport::Section(const std::string & heading, const std::string & paragraph)
{
  m_Body += "<h2>" + HtmlEscape(heading) + "</h2>\n";
  if (!paragraph.empty())
  {
    this->Paragraph(paragraph);
  }
}

void
HtmlReport::Paragraph(const std::string & text)
{
  m_Body += "<p>" + HtmlEscape(text) + "</p>\n";
}

void
HtmlReport::Table(const std::vector<std::string> & header, const std::vector<std::vector<std::string>> & rows)
{
  m_Body += "<table><tr>";
  for (const auto & h : header)
  {
    m_Body += "<th>" + HtmlEscape(h) + "</th>";
  }
  m_Body += "</tr>\n";
  for (const auto & r : rows)
  {
    m_Body += "<tr>";
    for (const auto & c : r)
    {
      // Numbers (with an optional short unit after a space) right-aligned, text left-aligned.
      char *       end = nullptr;
      const double v = std::strtod(c.c_str(), &end);
      const bool   numeric = !c.empty() && end != c.c_str() && std::isfinite(v) &&
                           (*end == '\0' || (*end == ' ' && std::strlen(end + 1) <= 3)); // "3.2 s", "12 ms"
      m_Body += (numeric || c == "-" ? "<td>" : "<td class=\"text\">") + HtmlEscape(c) + "</td>";
    }
    m_Body += "</tr>\n";
  }
  m_Body += "</table>\n";
}

void
HtmlReport::Figure(const std::vector<std::string> & images, const std::vector<std::string> & captions)
{
  m_Body += "<div class=\"row\">";
  for (size_t k = 0; k < images.size(); ++k)
  {
    m_Body += "<figure><img src=\"" + HtmlEscape(images[k]) + "\" alt=\"" +
              HtmlEscape(k < captions.size() ? captions[k] : images[k]) + "\"><figcaption>" +
              HtmlEscape(k < captions.size() ? captions[k] : "") + "</figcaption></figure>";
  }
  m_Body += "</div>\n";
}

void
HtmlReport::RawFigure(const std::string & html, const std::string & caption)
{
  m_Body += "<figure>" + html + "<figcaption>" + HtmlEscape(caption) + "</figcaption></figure>\n";
}

void
HtmlReport::RawFigures(const std::vector<std::string> & htmls, const std::vector<std::string> & captions)
{
  m_Body += "<div class=\"row\">";
  for (size_t k = 0; k < htmls.size(); ++k)
  {
    m_Body += "<figure>" + htmls[k] + "<figcaption>" + HtmlEscape(k < captions.size() ? captions[k] : "") +
              "</figcaption></figure>";
  }
  m_Body += "</div>\n";
}

void
HtmlReport::Write(const std::string & fileName) const
{
  std::string html =
    "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>" + HtmlEscape(m_Title) +
    "</title>\n<style>body{font-family:sans-serif;max-width:1200px;margin:2em auto;color:#222}"
    "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:4px 10px;"
    "text-align:right}th{background:#eee}td.text{text-align:left}.row{display:flex;flex-wrap:wrap;gap:12px}"
    "figure{margin:0}img{width:380px;max-width:100%;max-height:420px;object-fit:contain;image-"
    "rendering:pixelated;border:1px solid #ccc}"
    "figcaption{font-size:85%;color:#555;max-width:380px}figure>svg+figcaption{max-width:none}</"
    "style></head><body>\n<h1>" +
    HtmlEscape(m_Title) + "</h1>\n" + m_Body + "</body></html>\n";
  itk::spinereg::WriteTextFileAtomic(fileName, html);
}

} // namespace spinereg
