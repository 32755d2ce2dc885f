/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkVolumeGradientImageToImageMetric_h
#define itkVolumeGradientImageToImageMetric_h

#include "SpineRegVolumeGradientExport.h"
#include "itkGradientImageSimilarity.h"
#include "itkGradientVolume.h"
#include "itkObjectToObjectMetricBase.h"
#include "itkVolumeGradientRenderingFilter.h"
#include "itkXRayViewGeometry.h"

#include <atomic>
#include <string>
#include <vector>

namespace itk
{
/** \class VolumeGradientImageToImageMetric
 * \brief 2D/3D similarity between a CT's gradient volume and one or more
 * X-ray views (Wein, Roeper and Navab 2005), as an ITK v4 metric.
 *
 * The moving transform maps world (X-ray) points to CT points; its
 * parameters are the metric's parameters. Four modes:
 *  - VRT: trilinear ray-cast DRR of the windowed attenuation, 2D Sobel, then
 *    the gradient similarity (the reference, slow);
 *  - VGR: volume gradient rendering (GradientVolume dense image + octree),
 *    then the gradient similarity;
 *  - VGC: splat each significant voxel i into the X-ray gradient images:
 *    `S = sum_i lambda_i [(g_i . a_u) Xu(p_i) + (g_i . a_v) Xv(p_i)]` with
 *    a_u, a_v the detector's pixel axes in CT space and bilinear
 *    interpolation; no DRR, no normalisation (S is divided by a constant,
 *    sum_i |g_i| * mean pixel spacing * rms(X) fixed at Initialize(), so the
 *    value is O(1)). Analytic derivative.
 *  - NormalizedVGC: the same splat into gradient buffers (bilinear splat),
 *    then the gradient similarity (the fix of VGC's missing normalisation).
 *
 * GetValue() returns the value to MINIMISE: the negated mean over views of the
 * similarity. GetDerivative() follows ITK v4's convention (as
 * MeanSquaresImageToImageMetricv4): it returns the NEGATIVE gradient of the
 * value, a descent direction. VGC's derivative is analytic; the other modes
 * use central finite differences with FiniteDifferenceSteps.
 *
 * The X-ray images are in line integrals (a view whose intensity is Raw is
 * converted with -log(I / max I)); their gradient images are the 3x3 Sobel
 * derivatives (per pixel) after a Gaussian smoothing of XRaySmoothingSigma
 * pixels (the rendered images of VRT, VGR and NormalizedVGC get the same
 * smoothing). DetectorShrinkFactor > 1 renders and compares on a coarser
 * detector (block averages of the X-ray) in VRT, VGR and NormalizedVGC.
 *
 * EvaluateAt() is const and thread-safe: a population evaluator
 * (VolumeGradientPopulationEvaluator) may call it from several threads at once.
 *
 * Errors (itk::ExceptionObject from Initialize()): no gradient volume, no
 * view, an X-ray that does not match its view or holds NaN, a blank X-ray
 * (zero gradient variance), a gradient volume without the data the mode needs,
 * and no overlap: no significant voxel projects onto any detector at the
 * initial pose. During optimisation a pose with no overlap costs 0 (the
 * similarity of unrelated images) instead of throwing.
 *
 * \ingroup SpineRegVolumeGradient
 */
class SpineRegVolumeGradient_EXPORT VolumeGradientImageToImageMetric : public ObjectToObjectMetricBaseTemplate<double>
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(VolumeGradientImageToImageMetric);

  using Self = VolumeGradientImageToImageMetric;
  using Superclass = ObjectToObjectMetricBaseTemplate<double>;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;
  itkNewMacro(Self);
  itkTypeMacro(VolumeGradientImageToImageMetric, ObjectToObjectMetricBaseTemplate);

  using MeasureType = Superclass::MeasureType;
  using DerivativeType = Superclass::DerivativeType;
  using ParametersType = Superclass::ParametersType;
  using NumberOfParametersType = Superclass::NumberOfParametersType;
  using TransformType = spinereg::LinearTransformType;
  using XRayImageType = Image<float, 2>;

  enum class ModeEnum
  {
    VRT,
    VGR,
    VGC,
    NormalizedVGC
  };
  /** "vrt", "vgr", "vgc", "nvgc"; throws on anything else. */
  static ModeEnum
  ModeFromString(const std::string & name);
  static std::string
  ModeToString(ModeEnum mode);

  /** The CT's gradient volume (GradientVolumeFilter::GetGradientVolume());
   * Initialize() updates its source first. */
  itkSetConstObjectMacro(GradientVolume, GradientVolume);
  itkGetConstObjectMacro(GradientVolume, GradientVolume);
  /** World-to-CT transform being optimised (MatrixOffsetTransformBase, e.g. Euler3D). */
  itkSetObjectMacro(Transform, TransformType);
  itkGetModifiableObjectMacro(Transform, TransformType);
  /** Which computation (see the class documentation). */
  itkSetEnumMacro(Mode, ModeEnum);
  itkGetEnumMacro(Mode, ModeEnum);
  /** Similarity used by VRT, VGR and NormalizedVGC. */
  itkSetEnumMacro(Similarity, spinereg::GradientSimilarityEnum);
  itkGetEnumMacro(Similarity, spinereg::GradientSimilarityEnum);
  /** Ray sampling step (mm) of VRT and VGR; 0 means the CT's smallest spacing. */
  itkSetMacro(StepLength, double);
  itkGetConstMacro(StepLength, double);
  /** Octree skipping in VGR. */
  itkSetMacro(UseOctree, bool);
  itkGetConstMacro(UseOctree, bool);
  itkBooleanMacro(UseOctree);
  /** Gaussian smoothing (pixels of the compared detector) before the 2D Sobel. */
  itkSetMacro(XRaySmoothingSigma, double);
  itkGetConstMacro(XRaySmoothingSigma, double);
  /** Coarser detector for VRT, VGR and NormalizedVGC (1 = full resolution). */
  itkSetMacro(DetectorShrinkFactor, unsigned int);
  itkGetConstMacro(DetectorShrinkFactor, unsigned int);
  /** Pattern-intensity sigma as a fraction of the X-ray gradient std. */
  itkSetMacro(PatternIntensitySigmaFactor, double);
  itkGetConstMacro(PatternIntensitySigmaFactor, double);
  /** Threads used inside one evaluation (rendering rows, splat chunks); 1 = serial. */
  itkSetMacro(NumberOfWorkUnits, unsigned int);
  itkGetConstMacro(NumberOfWorkUnits, unsigned int);
  /** Central finite-difference steps per parameter (for modes without an
   * analytic derivative); empty means 1e-3 for the first three parameters
   * (Euler angles, rad) and 0.05 (mm) for the others. */
  void
  SetFiniteDifferenceSteps(const ParametersType & steps)
  {
    m_FiniteDifferenceSteps = steps;
    this->Modified();
  }

  /** Adds a view and its X-ray image (line integrals unless the view says Raw).
   * \param view the geometry. \param xray its image (size and spacing of the view). */
  void
  AddView(const XRayViewGeometry & view, const XRayImageType * xray);
  void
  ClearViews();
  unsigned int
  GetNumberOfViews() const
  {
    return static_cast<unsigned int>(m_Views.size());
  }

  /** Checks the inputs and precomputes the X-ray gradient images. */
  void
  Initialize() override;

  MeasureType
  GetValue() const override;
  void
  GetDerivative(DerivativeType & derivative) const override;
  void
  GetValueAndDerivative(MeasureType & value, DerivativeType & derivative) const override;

  /** Thread-safe value at a parameter vector (the transform is not changed).
   * \param parameters full transform parameters.
   * \param workUnits threads for this evaluation (0 = NumberOfWorkUnits). */
  MeasureType
  EvaluateAt(const ParametersType & parameters, unsigned int workUnits = 0) const;
  /** Thread-safe VGC value and analytic cost gradient (d value / d parameter,
   * NOT negated) at a parameter vector; throws in other modes. */
  void
  EvaluateVGCWithGradient(const ParametersType & parameters, MeasureType & value, DerivativeType & gradient) const;

  /** Number of significant voxels that project inside detector `view` at the
   * transform's current parameters. */
  SizeValueType
  CountProjectedVoxels(unsigned int view) const;

  /** The rendered (or splatted) gradient images of one view at the current
   * parameters, on the compared detector (for tests and pictures). */
  void
  RenderViewGradients(unsigned int view, XRayImageType::Pointer & iu, XRayImageType::Pointer & iv) const;
  /** The X-ray's gradient images of one view, as the metric compares them. */
  void
  GetXRayGradients(unsigned int view, XRayImageType::Pointer & xu, XRayImageType::Pointer & xv) const;

  /** Evaluations (EvaluateAt, GetValue, finite-difference and analytic
   * derivative calls) since construction or ResetNumberOfEvaluations(). */
  SizeValueType
  GetNumberOfEvaluations() const
  {
    return m_NumberOfEvaluations.load();
  }
  void
  ResetNumberOfEvaluations()
  {
    m_NumberOfEvaluations = 0;
  }

  NumberOfParametersType
  GetNumberOfParameters() const override;
  NumberOfParametersType
  GetNumberOfLocalParameters() const override;
  void
  SetParameters(ParametersType & params) override;
  const ParametersType &
  GetParameters() const override;
  bool
  HasLocalSupport() const override
  {
    return false;
  }
  void
  UpdateTransformParameters(const DerivativeType & derivative, ParametersValueType factor = 1.0) override;

protected:
  VolumeGradientImageToImageMetric() = default;
  ~VolumeGradientImageToImageMetric() override = default;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;

private:
  struct ViewData
  {
    XRayViewGeometry            View;     // full-resolution view
    XRayImageType::ConstPointer XRay;     // as given
    XRayViewGeometry            Compared; // shrunk view (VRT/VGR/NVGC)
    std::vector<float>          Xu, Xv;   // full-resolution X-ray gradients (VGC)
    std::vector<float>          Xuv;      // the same interleaved (u, v per pixel): one cache line per splat
    std::vector<float>          Cu, Cv;   // compared-detector X-ray gradients
    double                      VGCNormalisation{ 1.0 };
  };

  TransformType::Pointer
  MakeTransformAt(const ParametersType & parameters) const;
  double
  ViewSimilarity(const ViewData & vd, const TransformType * T, unsigned int workUnits) const;
  double
  SplatVGC(const ViewData & vd, const TransformType * T, double * gradient, unsigned int workUnits) const;
  void
  SplatBuffers(const ViewData & vd, const TransformType * T, float * iu, float * iv) const;
  double
  ResolvedStep() const;

  GradientVolume::ConstPointer       m_GradientVolume;
  TransformType::Pointer             m_Transform;
  ModeEnum                           m_Mode{ ModeEnum::VGC };
  spinereg::GradientSimilarityEnum   m_Similarity{ spinereg::GradientSimilarityEnum::GradientCorrelation };
  double                             m_StepLength{ 0.0 };
  bool                               m_UseOctree{ true };
  double                             m_XRaySmoothingSigma{ 1.0 };
  unsigned int                       m_DetectorShrinkFactor{ 1 };
  double                             m_PatternIntensitySigmaFactor{ 0.5 };
  unsigned int                       m_NumberOfWorkUnits{ 1 };
  ParametersType                     m_FiniteDifferenceSteps;
  std::vector<ViewData>              m_Views;
  bool                               m_Initialized{ false };
  mutable std::atomic<SizeValueType> m_NumberOfEvaluations{ 0 };
};

} // namespace itk

#endif
