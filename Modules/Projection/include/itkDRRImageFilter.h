/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkDRRImageFilter_h
#define itkDRRImageFilter_h

#include "SpineRegProjectionExport.h"
#include "itkDRRImageFilterEnums.h"
#include "itkImageToImageFilter.h"
#include "itkTransform.h"
#include "itkXRayViewGeometry.h"

#include <atomic>
#include <cstddef>
#include <iosfwd>
#include <memory>
#include <vector>

namespace itk
{
namespace DRRImageFilterDetail
{
/** The buffer of DRRImageFilter's attenuation cache (float mu, or 16-bit
 * integers: see DRRImageFilter). Unlike a std::vector it is not zero-filled
 * (the cache build writes every element), and its memory is 2 MiB-aligned
 * and advised to use transparent huge pages (Linux), so that building a
 * cache of a few hundred MB takes few page faults, taken by the threads that
 * fill it. Resize() to the current size keeps the memory. The elements start
 * Lead zero bytes into it (element -1 is 0: what the running sums of
 * RunningQ16 read before the first). */
class SpineRegProjection_EXPORT AttenuationBuffer
{
public:
  /** Bytes in front of element 0, zero. */
  static constexpr std::size_t Lead = 64;

  /** `count` elements of `elementSize` bytes each. */
  void
  Resize(std::size_t count, std::size_t elementSize);
  void
  Clear();
  template <typename T>
  T *
  Data()
  {
    return m_Data ? reinterpret_cast<T *>(static_cast<char *>(m_Data.get()) + Lead) : nullptr;
  }
  template <typename T>
  const T *
  Data() const
  {
    return m_Data ? reinterpret_cast<const T *>(static_cast<const char *>(m_Data.get()) + Lead) : nullptr;
  }
  /** Bytes per element (0 when empty). */
  std::size_t
  ElementSize() const
  {
    return m_ElementSize;
  }

private:
  struct Free
  {
    void
    operator()(void * p) const;
  };
  std::unique_ptr<void, Free> m_Data;
  std::size_t                 m_Count{ 0 };
  std::size_t                 m_ElementSize{ 0 };
};
template <typename TCacheValue>
struct SiddonVolume;
} // namespace DRRImageFilterDetail

/** \class DRRImageFilter
 * \brief Digitally reconstructed radiograph of a CT for one X-ray view.
 *
 * The input is a CT in Hounsfield units. Each output pixel (i, j) holds the
 * line integral of the linear attenuation `mu = MuWater * (1 + HU/1000)`
 * (clamped at 0; HU below Threshold count as 0 when a threshold is set) along
 * the ray from the view's source to the detector pixel centre (i, j):
 * `integral over lambda in [0, 1] of mu(T(s + lambda (d - s))) |d - s| dlambda`,
 * with mu in 1/mm and lengths in world millimetres, so the value is unitless.
 *
 * Geometry: the view (XRayViewGeometry) lives in world space (the X-ray or
 * intraoperative frame). The transform maps world points to CT physical
 * points, `p_ct = T(p_world)`, the convention of a registration result
 * (docs/formats.md). It must be linear (rigid or affine), so that a ray maps
 * to a ray; the default is the identity. The CT's origin, spacing and
 * direction are all honoured. The output image has the view's size and
 * spacing, origin 0 and identity direction (XRayViewGeometry::AllocateImage()).
 *
 * Speed: the attenuation volume is computed once per input change (a buffer
 * with a one-voxel zero border, cached on the input's modification time,
 * MuWater and Threshold) together with a coarse grid of blocks of
 * BlockSize^3 voxels that records which blocks are all zero. Each ray is
 * clipped to the volume in continuous index space (slab method). Siddon
 * computes the integral exactly, plane by plane along the cache's fastest
 * axis where the ray crosses the other axes' planes rarely (each run of
 * voxels between two such crossings summed at once; two rays of a detector
 * column in turn), else voxel by voxel; the empty blocks at the ray's ends
 * (voxel by voxel: all of them) are skipped. The detector is walked in bands
 * of 128 rows, column by column, for the processor's caches.
 * Trilinear walks the blocks (3D DDA), skips the empty ones and samples the
 * others at a fixed step. Both results are independent of the block grid and
 * of the skipping, bit for bit. The cache is stored with the axis along
 * which the rays mostly run fastest (GetPreferredMemoryAxis()). A CT of integer HU (an integer pixel
 * type, or float holding integers, from -1000 to 64535) is cached in 16 bits
 * as q = HU + 1000 (0 below), exactly: mu = MuWater q / 1000, the factor
 * applied to each ray's integral, which is thus the same sum of exact terms
 * in double; any other CT as float mu. For Siddon, a 16-bit cache whose q
 * are all at most 4095 (HU <= 3095) is held as running sums along the rays'
 * axis, so that a run of voxels between two crossings is one difference of
 * two sums (GetAttenuationCacheIsRunningSums(); the same DRR bit for bit;
 * trilinear gets the values back, in place).
 * Rows of the detector are
 * processed in parallel (DynamicThreadedGenerateData); progress is reported.
 *
 * Errors (itk::ExceptionObject with a message): no input, an empty input, a
 * NaN or infinite voxel, an unset or invalid view, a non-linear transform, a
 * step length or MuWater that is not positive. If no ray meets the CT the
 * output is all zero and a warning is issued, or an exception is thrown when
 * ErrorOnNoIntersection is on.
 *
 * \ingroup SpineRegProjection
 */
template <typename TInputImage, typename TOutputImage = Image<float, 2>>
class ITK_TEMPLATE_EXPORT DRRImageFilter : public ImageToImageFilter<TInputImage, TOutputImage>
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(DRRImageFilter);

  static_assert(TInputImage::ImageDimension == 3, "DRRImageFilter needs a 3D input image");
  static_assert(TOutputImage::ImageDimension == 2, "DRRImageFilter produces a 2D image");

  using Self = DRRImageFilter;
  using Superclass = ImageToImageFilter<TInputImage, TOutputImage>;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;

  itkNewMacro(Self);
  itkTypeMacro(DRRImageFilter, ImageToImageFilter);

  using InputImageType = TInputImage;
  using OutputImageType = TOutputImage;
  using InputPixelType = typename InputImageType::PixelType;
  using OutputPixelType = typename OutputImageType::PixelType;
  using OutputImageRegionType = typename OutputImageType::RegionType;
  using TransformType = Transform<double, 3, 3>;
  using TransformConstPointer = typename TransformType::ConstPointer;
  using MethodEnum = DRRImageFilterEnums::Method;

  /** The X-ray view (source, detector); validated at update. */
  void
  SetView(const XRayViewGeometry & view);
  const XRayViewGeometry &
  GetView() const
  {
    return m_View;
  }

  /** Maps world (X-ray space) points to CT physical points. Must be linear
   * (rigid or affine; TransformBase::IsLinear()), else an exception is thrown
   * here. nullptr means the identity (the default). */
  void
  SetTransform(const TransformType * transform);
  itkGetConstObjectMacro(Transform, TransformType);

  /** Siddon (default) or Trilinear. */
  itkSetEnumMacro(Method, MethodEnum);
  itkGetEnumMacro(Method, MethodEnum);

  /** Sampling step of the Trilinear method in world mm; must be positive
   * (throws otherwise). Until it is set, half of the smallest CT spacing is
   * used (UseAutomaticStepLength()). */
  void
  SetStepLength(double step);
  /** The step set with SetStepLength(), or 0 while the automatic step is used. */
  itkGetConstMacro(StepLength, double);
  /** Return to the automatic step: half the smallest CT spacing. */
  void
  UseAutomaticStepLength();
  /** The step the Trilinear method uses for the current input (mm). */
  double
  GetEffectiveStepLength() const;

  /** Voxels whose HU value is below this threshold count as mu = 0. Setting a
   * threshold enables it; RemoveThreshold() disables it (the default). */
  void
  SetThreshold(double thresholdHU);
  itkGetConstMacro(Threshold, double);
  itkGetConstMacro(UseThreshold, bool);
  void
  RemoveThreshold();

  /** Attenuation of water in 1/mm (default 0.02); positive and finite. */
  void
  SetMuWater(double muWater);
  itkGetConstMacro(MuWater, double);

  /** Edge length (voxels) of the empty-space-skipping blocks (default 8; 1 to 64). */
  itkSetClampMacro(BlockSize, unsigned int, 1, 64);
  itkGetConstMacro(BlockSize, unsigned int);

  /** Empty-space skipping (default on): rays jump over blocks whose mu and
   * whose neighbours' mu are all 0 (air below the threshold, outside the
   * body). It never changes a result, bit for bit; off walks every voxel. */
  itkSetMacro(EmptySpaceSkipping, bool);
  itkGetConstMacro(EmptySpaceSkipping, bool);
  itkBooleanMacro(EmptySpaceSkipping);

  /** Streamed input (default off): the input is pulled from its pipeline a
   * few slabs of slices at a time while the attenuation cache is built,
   * instead of being requested whole, so that a reader that can stream (an
   * uncompressed MetaImage, say) reads the CT once into the cache and no
   * CT-sized buffer exists. The cache then follows the input's pipeline
   * (GetPipelineMTime), not its buffer. Results are the same bit for bit. */
  itkSetMacro(StreamInput, bool);
  itkGetConstMacro(StreamInput, bool);
  itkBooleanMacro(StreamInput);

  /** When on, an update where no ray meets the CT throws instead of warning. */
  itkSetMacro(ErrorOnNoIntersection, bool);
  itkGetConstMacro(ErrorOnNoIntersection, bool);
  itkBooleanMacro(ErrorOnNoIntersection);

  /** Number of detector pixels whose ray met the CT in the last update. */
  SizeValueType
  GetNumberOfIntersectingRays() const
  {
    return m_NumberOfIntersectingRays;
  }

  /** Whether the last update's attenuation cache was the 16-bit one (integer
   * HU; see the class comment) rather than float mu. */
  bool
  GetAttenuationCacheIsCompact() const
  {
    return m_CacheCompact;
  }

  /** Whether the last update's 16-bit cache was held as running sums: for
   * Siddon, when every q = HU + 1000 is at most 4095 (HU <= 3095), so that a
   * run of up to 16 voxels along the rays' axis is the difference of two
   * sums, not a sum of its values. The same DRR bit for bit. */
  bool
  GetAttenuationCacheIsRunningSums() const
  {
    return m_CacheRunningSums;
  }

  /** Fraction of the empty-space blocks that are all zero (after an update). */
  double
  GetEmptyBlockFraction() const;

  /** The CT index axis (0, 1 or 2) along which the central ray of `view`
   * travels most, with the current input's geometry (its information is
   * enough) and transform. The attenuation cache stores this axis fastest, and
   * is rebuilt when a new view prefers another: several views rendered in
   * order of this axis convert the CT at most once per axis (RenderDRRs()).
   * The layout never changes a result. */
  unsigned int
  GetPreferredMemoryAxis(const XRayViewGeometry & view) const;

protected:
  DRRImageFilter();
  ~DRRImageFilter() override = default;

  void
  VerifyPreconditions() ITKv5_CONST override;
  void
  VerifyInputInformation() ITKv5_CONST override;
  void
  GenerateOutputInformation() override;
  void
  GenerateInputRequestedRegion() override;
  void
  EnlargeOutputRequestedRegion(DataObject * output) override;
  void
  BeforeThreadedGenerateData() override;
  void
  DynamicThreadedGenerateData(const OutputImageRegionType & outputRegionForThread) override;
  void
  AfterThreadedGenerateData() override;

  void
  PrintSelf(std::ostream & os, Indent indent) const override;

private:
  /** (Re)builds the padded attenuation buffer and the block grid if the input
   * or the attenuation parameters changed since the last build. */
  void
  UpdateAttenuationCache();
  /** Rays of a view in padded continuous index: c(lambda) = Source + lambda
   * dir(i, j), dir(i, j) = Dir0 + i DirU + j DirV; FastAxis is the dominant
   * axis of the central ray. */
  struct RayGeometry
  {
    double       Source[3];
    double       Dir0[3];
    double       DirU[3];
    double       DirV[3];
    unsigned int FastAxis;
  };
  RayGeometry
  ComputeRayGeometry(const XRayViewGeometry & view) const;

  template <bool VTrilinear, typename TCacheValue>
  double
  IntegrateRay(const double origin[3], const double direction[3], double lambdaIn, double lambdaOut, double dLambda)
    const;

  /** The compact cache as running sums for Siddon, as values for trilinear. */
  void
  UpdateCacheEncoding();

  /** What Siddon's walks read of the cache (this update's layout and rays). */
  template <typename TCacheValue>
  DRRImageFilterDetail::SiddonVolume<TCacheValue>
  SiddonCache() const;

  XRayViewGeometry      m_View;
  TransformConstPointer m_Transform;
  MethodEnum            m_Method{ MethodEnum::Siddon };
  double                m_StepLength{ 0.0 };
  double                m_Threshold{ 0.0 };
  bool                  m_UseThreshold{ false };
  double                m_MuWater{ 0.02 };
  unsigned int          m_BlockSize{ 8 };
  bool                  m_EmptySpaceSkipping{ true };
  bool                  m_StreamInput{ false };
  bool                  m_ErrorOnNoIntersection{ false };

  // Attenuation cache: padded by one zero voxel on each side.
  DRRImageFilterDetail::AttenuationBuffer m_Mu;
  std::vector<unsigned char>              m_BlockNonEmpty;
  std::vector<std::int32_t>               m_BlockColumns; // non-empty range of each block column along the rays' axis
  SizeValueType                           m_PaddedSize[3]{ 0, 0, 0 };
  OffsetValueType                         m_Stride[3]{ 0, 0, 0 };
  SizeValueType                           m_BlockGridSize[3]{ 0, 0, 0 };
  unsigned int                            m_CacheBlockSize{ 0 };
  bool                                    m_CacheEmptySpaceSkipping{ true };
  unsigned int                            m_CacheFastAxis{ 0 };
  const void *                            m_CacheInput{ nullptr };
  const void *                            m_CacheBuffer{ nullptr };
  ModifiedTimeType                        m_CacheInputMTime{ 0 };
  ModifiedTimeType                        m_CacheInputUpdateMTime{ 0 };
  double                                  m_CacheMuWater{ -1.0 };
  bool                                    m_CacheUseThreshold{ false };
  double                                  m_CacheThreshold{ 0.0 };
  // The cache holds q = HU + 1000 as uint16 (mu = m_CacheMuWater q / 1000), else float mu.
  bool m_CacheCompact{ false };
  // A compact cache for Siddon, held as running sums (RunningQ16) where every q allows it
  // (refused: a q did not), turned back into the values for trilinear.
  bool m_CacheRunningSums{ false };
  bool m_CacheRunningSumsRefused{ false };

  // Per update: the view's rays (world length of a ray: |d - s|).
  RayGeometry m_Rays{};
  double      m_EffectiveStep{ 0.0 };

  std::atomic<SizeValueType> m_IntersectingRaysAccumulator{ 0 };
  SizeValueType              m_NumberOfIntersectingRays{ 0 };
};

// The common instantiations live in the library (src/itkDRRImageFilter.cxx).
extern template class DRRImageFilter<Image<float, 3>, Image<float, 2>>;
extern template class DRRImageFilter<Image<short, 3>, Image<float, 2>>;
} // namespace itk

#ifndef ITK_MANUAL_INSTANTIATION
#  include "itkDRRImageFilter.hxx"
#endif

#endif
