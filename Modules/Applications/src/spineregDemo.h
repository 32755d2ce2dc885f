/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef spineregDemo_h
#define spineregDemo_h

// spinereg demo's parts: DemoRun holds what its stages share (the phantom
// case, the common start, each method's result, the report); the stages that
// register are in spineregDemoCommand.cxx, the figures and the summary in
// spineregDemoFigures.cxx.
#include "spineregArguments.h"
#include "spineregEvaluate.h"
#include "spineregReport.h"

#include "itkRadiativeGaussianRegistration.h"
#include "itkSpineRegCaseTruth.h"
#include "itkSpineRegPhantomCase.h"
#include "itkSpineRegUltrasoundRegistration.h"
#include "itkSpineRegXRayRegistration.h"

#include <chrono>
#include <functional>
#include <string>
#include <vector>

namespace spinereg
{
namespace demo
{
using namespace itk::spinereg;

double
seconds(std::chrono::steady_clock::time_point t0);

/** Normalised cross-correlation of two images of the same size. */
double
ncc(const ProjectionImageType * a, const ProjectionImageType * b);

/** Gradient correlation: mean NCC of the row and column differences. */
double
gradientCorrelation(const ProjectionImageType * a, const ProjectionImageType * b);

/** The CT resampled through a world-to-CT pose onto a reference grid. */
CTImageType::Pointer
resampleThrough(const CTImageType * ct, const RigidTransformType * pose, const itk::ImageBase<3> * reference);

/** A contour drawn over slices: volume on the base grid, threshold, colour. */
struct SliceContour
{
  const CTImageType * Volume;
  double              Threshold;
  unsigned char       R, G, B;
};

/** How one slice is cut and shown (see ExtractSlice). */
struct SliceSpec
{
  unsigned    Normal, Column, Row;
  bool        FlipRows;
  std::string Name;
};

/** The three orthogonal slices of an axis-aligned LPS volume: sagittal
 * (posterior right), coronal and axial (anterior up), superior up. */
std::vector<SliceSpec>
anatomicalSlices();

/** Slices of `base` through index `centre`, with contours; grey window
 * [low, high] (percentiles 1-99.5 when low >= high); returns the PNG names. */
std::vector<std::string>
writeSlices(const std::string &               dir,
            const std::string &               prefix,
            const CTImageType *               base,
            const itk::Index<3> &             centre,
            const std::vector<SliceContour> & contours,
            const std::vector<SliceSpec> &    specs,
            double                            low = 0.0,
            double                            high = 0.0);

/** Slices of an ultrasound volume in its own index grid, named by anatomy:
 * the index axis closest to the beam is depth (shown downwards, as on a
 * scanner), the remaining one closest to world z is superior-inferior. */
std::vector<SliceSpec>
ultrasoundSlices(const UltrasoundImageType * us, const itk::Vector<double, 3> & beam);

struct SummaryRow
{
  std::string Stage, Result, Time;
};

/** One run of the demo: its stages in order, the files written into `out`,
 * messages naming `shown` (the folder the files will be in). */
class DemoRun
{
public:
  DemoRun(const Arguments & a, const std::string & out, const std::string & shown);

  /** Runs every stage; returns the names of the stages that failed. */
  std::vector<std::string>
  Run();

private:
  // 1-3c: the phantom, the DRRs and the registrations (spineregDemoCommand.cxx).
  void
  WritePhantom();
  void
  CompareDRRs();
  void
  PrepareRegistrations();
  void
  RegisterXRays();
  void
  RegisterUltrasound();
  void
  RegisterGaussianRoute();
  void
  ReportRegistrations();
  // 4-8 and the summary (spineregDemoFigures.cxx).
  void
  ReportPerVertebraErrors();
  void
  ReportConvergence();
  void
  ReportUltrasoundSlices();
  void
  ReportReconstruction();
  void
  ReportSurfaces();
  void
  ReportSummary();

  /** The mean over `levels` (all when empty) of the vertebrae's TREs. */
  double
  MeanTRE(const RigidTransformType * t, const std::vector<int> & levels) const;
  /** Runs one stage: a progress line, its summary row; a stage that throws
   * is recorded as failed (and as a registration row) and the demo goes on. */
  void
  RunStage(const std::string & name, const std::function<std::string()> & body);
  /** A method's optimiser history for the convergence plots. */
  void
  AddConvergence(const std::string &                                        name,
                 const std::vector<std::pair<itk::SizeValueType, double>> & history,
                 const std::vector<size_t> &                                starts,
                 const std::string &                                        measure,
                 double                                                     final);

  /** Convergence of every method: its optimiser's history (evaluations, best
   * value so far), the index of each stage's first entry, and the measure. */
  struct MethodConvergence
  {
    std::string                            Name;
    std::vector<std::pair<double, double>> Points;
    std::vector<size_t>                    StageStarts;
    std::string                            Measure;
    double                                 Final;
  };

  const Arguments &                              m_Arguments;
  const std::string                              m_Out;
  const std::string                              m_Shown;
  const std::string                              m_CaseDir;
  std::vector<SummaryRow>                        m_Summary;
  HtmlReport                                     m_Report;
  ProgressPrinter::Pointer                       m_Progress;
  PhantomCaseOptions                             m_Options;
  CTImageType::Pointer                           m_CT;
  CaseTruth                                      m_Truth;
  EvaluationCase                                 m_Case;
  std::vector<ProjectionImageType::ConstPointer> m_XRays;
  std::vector<itk::XRayViewGeometry>             m_Views;
  itk::Point<double, 3>                          m_WorldCentre;
  RigidTransformType::Pointer                    m_Start;
  double                                         m_StartTRE{ 0.0 };
  // Per-vertebra TRE of every method (bars), in m_Case.Info order.
  std::vector<std::string>              m_TRESeries;
  std::vector<std::vector<double>>      m_TREValues;
  std::vector<std::vector<std::string>> m_RegistrationRows;
  std::vector<MethodConvergence>        m_Convergence;
  std::vector<std::string>              m_Failed;
  XRayRegistrationOptions               m_XRayOptions;
  PreparedXRayCT                        m_XRayCT;
  std::vector<itk::Point<double, 3>>    m_XRayTargets; // every vertebra's bounding-box corners, world
  RigidTransformType::Pointer           m_VGCResult;
  UltrasoundImageType::Pointer          m_Ultrasound;
  itk::Vector<double, 3>                m_UltrasoundBeam;
  RigidTransformType::Pointer           m_UltrasoundResult;
  GaussianRegistrationResult            m_Gaussian;
  int                                   m_GaussianLevel{ 0 };
};
} // namespace demo
} // namespace spinereg

#endif
