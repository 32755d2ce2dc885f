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
PlotSeries(const std::vector<std::vector<double>> & ys, unsigned width, unsigned height)
{
  auto                   img = RGBImage2D::New();
  RGBImage2D::SizeType   size = { { width, height } };
  RGBImage2D::RegionType region;
  region.SetSize(size);
  img->SetRegions(region);
  img->Allocate();
  RGBImage2D::PixelType white;
  white.Set(255, 255, 255);
  img->FillBuffer(white);
  double lo = 1e300, hi = -1e300;
  size_t nmax = 1;
  for (const auto & y : ys)
  {
    for (double v : y)
    {
      if (std::isfinite(v))
      {
        lo = std::min(lo, v);
        hi = std::max(hi, v);
      }
    }
    nmax = std::max(nmax, y.size());
  }
  if (!(hi > lo))
  {
    hi = lo + 1.0;
  }
  const int margin = 8;
  auto *    q = img->GetBufferPointer();
  auto      put = [&](int x, int y, unsigned char r, unsigned char g, unsigned char b) {
    if (x >= 0 && y >= 0 && x < int(width) && y < int(height))
    {
      q[y * width + x].Set(r, g, b);
    }
  };
  for (int x = margin; x < int(width) - margin; ++x)
  {
    put(x, height - margin, 0, 0, 0);
  }
  for (int y = margin; y <= int(height) - margin; ++y)
  {
    put(margin, y, 0, 0, 0);
  }
  const unsigned char colours[4][3] = { { 200, 30, 30 }, { 30, 90, 200 }, { 20, 150, 60 }, { 150, 60, 170 } };
  for (size_t s = 0; s < ys.size(); ++s)
  {
    const auto & y = ys[s];
    const auto * c = colours[s % 4];
    int          px = -1, py = -1;
    for (size_t k = 0; k < y.size(); ++k)
    {
      if (!std::isfinite(y[k]))
      {
        continue;
      }
      const int x = margin + int(std::lround((width - 2.0 * margin) * (nmax > 1 ? double(k) / (nmax - 1) : 0.0)));
      const int yy = height - margin - int(std::lround((height - 2.0 * margin) * (y[k] - lo) / (hi - lo)));
      if (px >= 0)
      {
        const int steps = std::max(std::abs(x - px), std::abs(yy - py)) + 1;
        for (int t = 0; t <= steps; ++t)
        {
          const int xi = px + (x - px) * t / steps;
          const int yi = py + (yy - py) * t / steps;
          put(xi, yi, c[0], c[1], c[2]);
          put(xi, yi + 1, c[0], c[1], c[2]);
        }
      }
      px = x;
      py = yy;
    }
  }
  return img;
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
      m_Body += "<td>" + HtmlEscape(c) + "</td>";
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
HtmlReport::Write(const std::string & fileName) const
{
  std::string html = "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>" + HtmlEscape(m_Title) +
                     "</title>\n<style>body{font-family:sans-serif;max-width:1200px;margin:2em auto;color:#222}"
                     "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:4px 10px;"
                     "text-align:right}th{background:#eee}.row{display:flex;flex-wrap:wrap;gap:12px}"
                     "figure{margin:0}img{max-width:380px;image-rendering:pixelated;border:1px solid #ccc}"
                     "figcaption{font-size:85%;color:#555;max-width:380px}</style></head><body>\n<h1>" +
                     HtmlEscape(m_Title) + "</h1>\n" + m_Body + "</body></html>\n";
  itk::spinereg::WriteTextFileAtomic(fileName, html);
}

} // namespace spinereg
