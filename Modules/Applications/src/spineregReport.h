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
#include <utility>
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

/** Grey-level rendering with a fixed window: `low` maps to black, `high` to
 * white (to show several images on one scale, e.g. a reconstruction beside
 * its truth). */
RGBImage2D::Pointer
ToRGBWindow(const FloatImage2D * image, double low, double high);

using FloatImage3D = itk::Image<float, 3>;

/** One slice of a volume, normal to index axis `axis` (0, 1 or 2) at index
 * `index` (clamped to the volume), as a 2D image oriented for display: for
 * axis 2 the columns run along index x and the rows along index y; for axes 0
 * and 1 the rows run along index z from its last slice to its first (so that
 * superior is up in an LPS volume whose z grows superiorly). Spacing follows
 * the two in-plane axes. */
FloatImage2D::Pointer
ExtractSlice(const FloatImage3D * volume, unsigned int axis, itk::IndexValueType index);

/** The general form: the slice normal to index axis `axis` at `index`, with
 * columns along index axis `columnAxis` and rows along `rowAxis` (the two
 * others), rows from the last index to the first when `flipRows`. */
FloatImage2D::Pointer
ExtractSlice(const FloatImage3D * volume,
             unsigned int         axis,
             itk::IndexValueType  index,
             unsigned int         columnAxis,
             unsigned int         rowAxis,
             bool                 flipRows);

/** Nearest-neighbour magnification by an integer factor (small slices
 * would otherwise be blurred by the browser). */
RGBImage2D::Pointer
Magnify(const RGBImage2D * rgb, unsigned int factor);

/** 1 on the boundary pixels of {pixel > threshold} (inside pixels with an
 * outside 4-neighbour), 0 elsewhere: a contour for OverlayEdges(.., 0.5, ..). */
FloatImage2D::Pointer
MaskContour(const FloatImage2D * image, double threshold);

/** A grouped bar chart as inline SVG: one group per entry of `groups`, one
 * bar per series (`values[s][g]`, NaN = no bar), with axes, ticks, a legend
 * and the y-axis label. */
std::string
SvgBarChart(const std::vector<std::string> &         groups,
            const std::vector<std::string> &         series,
            const std::vector<std::vector<double>> & values,
            const std::string &                      yLabel,
            unsigned                                 width = 760,
            unsigned                                 height = 300);

/** A convergence plot as inline SVG: the best value so far against the
 * number of evaluations (points[k] = (evaluations, value)), drawn as a
 * staircase. `stageStarts` holds the index of each stage's first point, for
 * optimisers whose stages (levels) differ in measure: each stage has its own
 * colour, the line breaks between stages and a dashed vertical line marks
 * each change; empty = one stage. `title` is written above the plot. */
std::string
SvgConvergencePlot(const std::string &                            title,
                   const std::vector<std::pair<double, double>> & points,
                   const std::vector<size_t> &                    stageStarts,
                   const std::string &                            xLabel,
                   const std::string &                            yLabel,
                   unsigned                                       width = 380,
                   unsigned                                       height = 250);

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
  /** Inserts HTML as it is (e.g. an SvgBarChart), inside a figure with a caption. */
  void
  RawFigure(const std::string & html, const std::string & caption);
  /** Several inline HTML figures side by side (wrapping), each with a caption. */
  void
  RawFigures(const std::vector<std::string> & htmls, const std::vector<std::string> & captions);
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
