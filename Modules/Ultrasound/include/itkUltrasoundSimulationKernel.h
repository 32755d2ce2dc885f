/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkUltrasoundSimulationKernel_h
#define itkUltrasoundSimulationKernel_h

#include "SpineRegUltrasoundExport.h"
#include "itkLC2Moments.h"
#include "itkSpineRegTypes.h"
#include "itkMultiThreaderBase.h"
#include "itkTransform.h"

#include <string>
#include <vector>

namespace itk
{
namespace spinereg
{
/** Ultrasound volumes (any intensity scale; the phantom writes 0..255). */
using UltrasoundImageType = Image<float, 3>;
/** Masks on the ultrasound grid: non-zero = inside the field of view. */
using UltrasoundMaskImageType = Image<unsigned char, 3>;

/** Per-voxel classes of the simulation's label output. */
enum UltrasoundVoxelClass : unsigned char
{
  /** Outside the field of view / mask, or not overlapping the CT. */
  UltrasoundOutside = 0,
  /** Ordinary tissue: f = alpha p + beta R + gamma. */
  UltrasoundNormal = 1,
  /** Full reflection (|grad mu| >= tau): f = max U. */
  UltrasoundBoneInterface = 2,
  /** Behind a bone interface (or the beam died out): f = psi. */
  UltrasoundOccluded = 3
};

/** \brief Probe model: the direction of the ultrasound beam at every point.
 *
 * Linear: one beam direction everywhere (any unit vector, not only an image
 * axis). Curvilinear: a fan from a virtual apex; the beam at x runs along
 * (x - apex)/|x - apex|; the field of view is the set of points at depth
 * |x - apex| in [MinimumDepth, MaximumDepth] whose angle from Axis, measured in
 * the (Axis, LateralDirection) plane, is within LateralHalfAngle and, in the
 * (Axis, Axis x LateralDirection) plane, within ElevationHalfAngle.
 * All vectors and points are physical (LPS, mm); angles in radians.
 * \ingroup SpineRegUltrasound */
struct SpineRegUltrasound_EXPORT UltrasoundProbeGeometry
{
  enum class ProbeType
  {
    Linear,
    Curvilinear
  };
  /** Linear or curvilinear. */
  ProbeType Type{ ProbeType::Linear };
  /** Linear probe: direction of propagation (need not be unit; normalised, must be non-zero). */
  Vector<double, 3> BeamDirection{ MakeVector(0.0, 0.0, 1.0) };
  /** Curvilinear probe: the virtual apex of the fan. */
  Point<double, 3> Apex{ MakePoint(0.0, 0.0, 0.0) };
  /** Curvilinear probe: the central beam direction. */
  Vector<double, 3> Axis{ MakeVector(0.0, 0.0, 1.0) };
  /** Curvilinear probe: the in-plane (lateral) direction of the fan, not parallel to Axis. */
  Vector<double, 3> LateralDirection{ MakeVector(1.0, 0.0, 0.0) };
  /** Curvilinear probe: half the lateral opening angle (rad). */
  double LateralHalfAngle{ 0.5 };
  /** Curvilinear probe: half the elevational opening angle (rad). */
  double ElevationHalfAngle{ 0.5 };
  /** Curvilinear probe: depth range from the apex (mm). */
  double MinimumDepth{ 0.0 };
  double MaximumDepth{ 1e9 };

  static UltrasoundProbeGeometry
  MakeLinear(const Vector<double, 3> & beamDirection);

  /** Throws an ExceptionObject for a zero or non-finite direction, parallel
   * axes, or an empty depth/angle range. */
  void
  Validate() const;

  /** The unit direction of the central beam: the linear probe's beam, the
   * curvilinear probe's fan axis. */
  Vector<double, 3>
  GetCentralBeamDirection() const;

  /** True for a linear probe; for a curvilinear one, whether x lies in the fan. */
  bool
  IsInsideFieldOfView(const Point<double, 3> & x) const;

private:
  static Vector<double, 3>
  MakeVector(double x, double y, double z)
  {
    Vector<double, 3> v;
    v[0] = x;
    v[1] = y;
    v[2] = z;
    return v;
  }
  static Point<double, 3>
  MakePoint(double x, double y, double z)
  {
    Point<double, 3> v;
    v[0] = x;
    v[1] = y;
    v[2] = z;
    return v;
  }
};

/** Constants of the simulation (Gill 2009; docs/ultrasound.md). */
struct SpineRegUltrasound_EXPORT UltrasoundSimulationParameters
{
  /** tau: |grad mu| at or above which a voxel fully reflects (HU per mm). */
  double BoneGradientThreshold{ 250.0 };
  /** a of the log compression log(1 + a R) / log(1 + a). */
  double LogCompression{ 30.0 };
  /** mu = HU + MuOffset (positive, impedance-like); clamped at >= 1. */
  double MuOffset{ 1024.0 };
  /** Mapped CT p = MappedCTScale * HU + MappedCTOffset (Wein 2008). */
  double MappedCTScale{ 1.36 };
  double MappedCTOffset{ -1429.0 };
};

/** The ultrasound on an LC2 evaluation grid: blocks of s^3 voxels averaged
 * over the field of view (a block counts if at least half of it is inside),
 * with the statistics of U that the LC2 metrics need. */
struct SpineRegUltrasound_EXPORT LC2EvaluationGrid
{
  ImageBase<3>::SizeType     Size{ { 0, 0, 0 } };
  ImageBase<3>::PointType    Origin;
  ImageBase<3>::SpacingType  Spacing;
  std::vector<float>         U;    // block means (0 outside the mask)
  std::vector<unsigned char> Mask; // 1 = the block is in the field of view
  double                     UMax{ 0.0 };
  double                     UMean{ 0.0 };
  double                     UVariance{ 0.0 };
};

/** Builds the evaluation grid of an ultrasound volume (fully buffered) for
 * shrink factor s >= 1; block centres are the centres of their s^3 voxels.
 * Throws an ExceptionObject (message prefixed with `what`) when the mask
 * selects no block or U is constant over the selected blocks.
 * \param us the ultrasound volume
 * \param mask optional field-of-view mask on the ultrasound grid (null = all)
 * \param shrink the factor s
 * \param what the caller's name for messages ("LC2", "groupwise LC2") */
SpineRegUltrasound_EXPORT LC2EvaluationGrid
MakeLC2EvaluationGrid(const UltrasoundImageType *     us,
                      const UltrasoundMaskImageType * mask,
                      unsigned int                    shrink,
                      const std::string &             what);

/** \brief The ultrasound simulation of Gill 2009 on raw buffers.
 *
 * The engine behind UltrasoundSimulationFilter and LC2Metric. The CT is
 * resampled (trilinear, edge-clamped) into the ultrasound grid through a
 * transform with a precomputed index-to-index mapping (affine transforms) and
 * only where the mask (dilated by one voxel for the gradient) needs it. Scan
 * lines are then marched slice by slice along the grid axis closest to the
 * beam: the beam intensity arriving at a voxel is interpolated (bilinear) in
 * the previous slice at the point one step upstream along the beam, so any
 * beam direction (and a fan) works in the ultrasound grid itself; for a beam
 * along a grid axis this is exactly the per-line recurrence of the thesis.
 * Each slice is processed in parallel over its rows; every reduction is done
 * in a fixed order, so results do not depend on the number of threads.
 * On a CPU with AVX2 (checked at run time; see SetUseSIMD) the resampling and
 * the march of a linear probe swept along grid axis 1 or 2 run 8 voxels of a
 * row at a time, and the resampling prefetches the CT of the next row.
 *
 * Per voxel, with mu = HU + 1024 and g = grad mu (central differences, HU/mm):
 * r = (d . g) |g| / (2 mu)^2 (clamped at 0: surfaces facing away reflect
 * nothing back), t = 1 - (|g| / (2 mu))^2 (clamped to [0, 1]), R = I_prev r,
 * I = I_prev t; |g| >= tau: bone interface, R = I_prev, everything after it
 * occluded. A steep edge is the interface on its bone side only: at the
 * first voxel where also the second difference of HU along the sweep axis is
 * <= 0 (at or past the edge's midpoint; the voxel before a step, whose
 * central difference already exceeds tau, reflects by the formula above), so
 * that the simulated surface lies at the bone's first voxel, where an
 * ultrasound shows it; a voxel with (|g| / 2 mu)^2 >= 1 (nothing transmitted)
 * is an interface wherever it lies. Outputs R' = log(1 + a R) / log(1 + a) and p = 1.36 HU - 1429.
 *
 * Not thread-safe (scratch buffers); use one kernel per thread.
 * \ingroup SpineRegUltrasound */
class SpineRegUltrasound_EXPORT UltrasoundSimulationKernel
{
public:
  using TransformType = Transform<double, 3, 3>;

  /** The CT in HU (kept by reference; must outlive the kernel). */
  void
  SetCT(const CTImageType * ct);
  /** The simulation grid: size, origin, spacing, direction. */
  void
  SetGrid(const ImageBase<3>::SizeType &      size,
          const ImageBase<3>::PointType &     origin,
          const ImageBase<3>::SpacingType &   spacing,
          const ImageBase<3>::DirectionType & direction);
  /** Copies the grid of an image's largest possible region. */
  void
  SetGridFromImage(const ImageBase<3> * image);
  /** Probe geometry (validated in Prepare). */
  void
  SetProbe(const UltrasoundProbeGeometry & probe);
  /** Simulation constants. */
  void
  SetParameters(const UltrasoundSimulationParameters & parameters);
  /** Optional mask on the grid (grid-sized, row-major as ITK buffers; non-zero
   * = evaluate). Combined with the fan of a curvilinear probe. nullptr = all. */
  void
  SetMask(const std::vector<unsigned char> * mask);
  /** Threads; nullptr = the global default multithreader. */
  void
  SetMultiThreader(MultiThreaderBase * threader);
  /** Whether the AVX2 paths may be used (default true; they are used only on
   * a CPU that has AVX2, checked at run time). They cover the resampling of
   * an affine transform and the march of a linear probe whose beam runs along
   * grid axis 1 or 2, over blocks of 8 voxels whose neighbours all lie in the
   * mask; everything else takes the scalar code. Both give the same
   * reflection, mapped CT and labels bit for bit (same operations in the same
   * order, no fused multiply-add); the LC2 moments are the same sums in
   * another order (4 double lanes), so they agree to rounding (within 1e-11
   * in the tests), and on either path they do not depend on the thread count.
   * This switch exists for tests and timing comparisons. */
  void
  SetUseSIMD(bool use)
  {
    m_UseSIMD = use;
  }
  bool
  GetUseSIMD() const
  {
    return m_UseSIMD;
  }
  /** Whether this CPU and build have the AVX2 paths. */
  static bool
  SIMDAvailable();

  /** Validates everything and precomputes the row ranges and mappings; throws. */
  void
  Prepare();

  /** Runs the simulation through `transform` (grid point -> CT point). Any
   * output pointer may be null; non-null ones must hold NumberOfVoxels values.
   * Voxels outside the mask get reflection 0, mapped 0, class Outside; voxels
   * in the mask but not overlapping the CT get class Outside (they still
   * transmit the beam). If `ultrasound` is non-null, the LC2 moments of the
   * in-mask overlapping voxels are accumulated into `moments`.
   * \param transform maps grid (ultrasound) physical points to CT physical points
   * \param reflection log-compressed reflection R' (or null)
   * \param mapped mapped CT p (or null)
   * \param label UltrasoundVoxelClass per voxel (or null)
   * \param ultrasound U on the grid, for the moments (or null)
   * \param moments receives the moments when ultrasound is non-null (or null) */
  void
  Run(const TransformType * transform,
      float *               reflection,
      float *               mapped,
      unsigned char *       label,
      const float *         ultrasound = nullptr,
      LC2Moments *          moments = nullptr);

  /** Runs the simulation on a CT that the caller has already sampled on the
   * grid, instead of resampling one CT through one transform: the seam for
   * callers that build the moving CT themselves (the groupwise compositing of
   * per-vertebra transforms). Prepare() still needs SetCT (it validates the CT
   * and its grid): set the CT the caller samples from.
   * \param huOnGrid HU per grid voxel (NumberOfVoxels values, ITK buffer order);
   *        only the voxels inside the row ranges (GetRowRange) are read
   * \param overlapOnGrid non-zero where the sampled CT covers the voxel
   * The other parameters are those of Run. */
  void
  RunOnSampledCT(const float *         huOnGrid,
                 const unsigned char * overlapOnGrid,
                 float *               reflection,
                 float *               mapped,
                 unsigned char *       label,
                 const float *         ultrasound = nullptr,
                 LC2Moments *          moments = nullptr);

  /** The voxels [lo, hi) along grid axis 0 of grid row `row` = i1 + n1 i2 that
   * the simulation reads (the mask dilated by one voxel); lo == hi when the row
   * is not needed. Valid after Prepare(). */
  void
  GetRowRange(SizeValueType row, int & lo, int & hi) const;

  SizeValueType
  GetNumberOfVoxels() const
  {
    return m_NumberOfVoxels;
  }
  /** Number of voxels the mask (and fan) selects. */
  SizeValueType
  GetNumberOfMaskVoxels() const
  {
    return m_NumberOfMaskVoxels;
  }
  /** Resamples the CT through `transform` onto the grid without the march
   * (the seam for measures that need the sampled CT alone, such as
   * IntensityGradientPatchLC2): afterwards GetSampledHU() holds HU on every
   * voxel of the mask dilated by one voxel (edge-clamped outside the CT) and
   * GetSampledOverlap() whether the CT covers it. Returns the number of mask
   * voxels the CT covers. Prepare() first. */
  SizeValueType
  SampleCT(const TransformType * transform);
  const float *
  GetSampledHU() const
  {
    return m_HU.data();
  }
  const unsigned char *
  GetSampledOverlap() const
  {
    return m_Overlap.data();
  }
  /** The mask combined with the fan (1 = evaluated), NumberOfVoxels values. Valid after Prepare(). */
  const std::vector<unsigned char> &
  GetFieldOfViewMask() const
  {
    return m_Mask;
  }
  /** Row-major 3x3 matrix taking an index-space gradient to a physical one (M^-T). Valid after Prepare(). */
  const double *
  GetGradientMatrix() const
  {
    return m_GradientMatrix;
  }
  /** The count and the sums of U and U^2 over the voxels the mask (and fan)
   * selects, in a fixed order (for LC2Moments::SetFieldOfViewTotals). Valid
   * after Prepare().
   * \param ultrasound U on the grid (NumberOfVoxels values) */
  void
  ComputeFieldOfViewTotals(const float * ultrasound, double & n, double & sumU, double & sumUU) const;
  const ImageBase<3>::SizeType &
  GetSize() const
  {
    return m_Size;
  }

private:
  void
  Resample(const TransformType * transform);
  void
  March(const float *         hu,
        const unsigned char * ov,
        float *               reflection,
        float *               mapped,
        unsigned char *       label,
        const float *         ultrasound,
        LC2Moments *          moments);

  const CTImageType *                m_CT{ nullptr };
  ImageBase<3>::SizeType             m_Size{ { 0, 0, 0 } };
  ImageBase<3>::PointType            m_Origin;
  ImageBase<3>::SpacingType          m_Spacing;
  ImageBase<3>::DirectionType        m_Direction;
  UltrasoundProbeGeometry            m_Probe;
  UltrasoundSimulationParameters     m_Parameters;
  const std::vector<unsigned char> * m_UserMask{ nullptr };
  MultiThreaderBase::Pointer         m_Threader;
  bool                               m_Prepared{ false };
  bool                               m_UseSIMD{ true };

  // Precomputed.
  SizeValueType              m_NumberOfVoxels{ 0 };
  SizeValueType              m_NumberOfMaskVoxels{ 0 };
  double                     m_IndexToPhysical[9]; // M = D S
  double                     m_PhysicalToIndex[9]; // M^-1
  double                     m_GradientMatrix[9];  // M^-T: physical gradient from index gradient
  std::vector<unsigned char> m_Mask;               // mask & fan
  std::vector<int>           m_RowLo;              // per grid row (i1 + n1 i2): needed range [lo, hi)
  std::vector<int>           m_RowHi;
  std::vector<unsigned char> m_Interior; // mask voxel whose 6 neighbours are in the grid and the mask
  std::vector<int>           m_SpanLo;   // per marched row (ks + nk jb): mask voxels along axis a in [lo, hi)
  std::vector<int>           m_SpanHi;
  unsigned                   m_SweepAxis{ 2 };
  int                        m_SweepSign{ 1 };

  // Scratch.
  std::vector<float>         m_HU;
  std::vector<unsigned char> m_Overlap;
  std::vector<float>         m_IPrev, m_ICur, m_OPrev, m_OCur;
  std::vector<LC2Moments>    m_RowMoments;
};

} // namespace spinereg
} // namespace itk

/** Declares the probe and simulation settings of a class that runs the
 * ultrasound simulation (members m_ProbeGeometry and m_SimulationParameters):
 * SetProbeGeometry / GetProbeGeometry (linear: beam direction; curvilinear:
 * fan), SetBeamDirection (a linear probe with this physical beam direction),
 * and SetSimulationParameters / GetSimulationParameters (tau at the
 * ultrasound's own resolution, a, the mu offset and the mapped-CT line).
 * Every setter calls Modified(). */
#define spineregUltrasoundSimulationSettingsMacro()                                                                    \
  void SetProbeGeometry(const ::itk::spinereg::UltrasoundProbeGeometry & probe)                                        \
  {                                                                                                                    \
    m_ProbeGeometry = probe;                                                                                           \
    this->Modified();                                                                                                  \
  }                                                                                                                    \
  const ::itk::spinereg::UltrasoundProbeGeometry & GetProbeGeometry() const                                            \
  {                                                                                                                    \
    return m_ProbeGeometry;                                                                                            \
  }                                                                                                                    \
  void SetBeamDirection(const ::itk::Vector<double, 3> & direction)                                                    \
  {                                                                                                                    \
    m_ProbeGeometry = ::itk::spinereg::UltrasoundProbeGeometry::MakeLinear(direction);                                 \
    this->Modified();                                                                                                  \
  }                                                                                                                    \
  void SetSimulationParameters(const ::itk::spinereg::UltrasoundSimulationParameters & p)                              \
  {                                                                                                                    \
    m_SimulationParameters = p;                                                                                        \
    this->Modified();                                                                                                  \
  }                                                                                                                    \
  const ::itk::spinereg::UltrasoundSimulationParameters & GetSimulationParameters() const                              \
  {                                                                                                                    \
    return m_SimulationParameters;                                                                                     \
  }                                                                                                                    \
  ITK_MACROEND_NOOP_STATEMENT

#endif
