/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef spineregReport_h
#define spineregReport_h

#include "itkImage.h"
#include "itkRGBPixel.h"

#include <string>
#include <vector>

namespace spinereg
{
using FloatImage2D = itk::Image<float, 2>;
using RGBImage2D = itk::Image<itk::RGBPixel<unsigned char>, 2>;

/** Grey-level rendering of a float image: the [low, high] percentiles map to
 * black and white (robust to outliers); `invert` for radiograph-style display
 * (high attenuation bright). */
RGBImage2D::Pointer
ToRGB(const FloatImage2D * image, double lowPercentile = 1.0, double highPercentile = 99.0, bool invert = false);

/** Paints the pixels of `edges` above its `fraction`-of-max level in colour. */
void
OverlayEdges(RGBImage2D *         rgb,
             const FloatImage2D * edges,
             double               fraction,
             unsigned char        r,
             unsigned char        g,
             unsigned char        b);

/** Gradient magnitude (central differences) of a 2D image. */
FloatImage2D::Pointer
GradientMagnitude(const FloatImage2D * image);

void
WritePNG(const RGBImage2D * rgb, const std::string & fileName);

/** A line plot (e.g. metric against evaluations) drawn into an RGB image,
 * with axes ticks marked by their values in the caption. */
RGBImage2D::Pointer
PlotSeries(const std::vector<std::vector<double>> & ys, unsigned width = 480, unsigned height = 240);

/** A small self-contained HTML report: sections of text, tables and images. */
class HtmlReport
{
public:
  explicit HtmlReport(std::string title);
  void
  Section(const std::string & heading, const std::string & paragraph = "");
  void
  Paragraph(const std::string & text);
  void
  Table(const std::vector<std::string> & header, const std::vector<std::vector<std::string>> & rows);
  /** Images side by side in one row, each with a caption; paths relative to the report. */
  void
  Figure(const std::vector<std::string> & images, const std::vector<std::string> & captions);
  void
  Write(const std::string & fileName) const;

private:
  std::string m_Title;
  std::string m_Body;
};

std::string
HtmlEscape(const std::string & s);
std::string
FormatNumber(double v, int precision = 3);

} // namespace spinereg

#endif
