/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkGradientVolume_h
#define itkGradientVolume_h

#include "SpineRegVolumeGradientExport.h"
#include "itkCovariantVector.h"
#include "itkDataObject.h"
#include "itkImage.h"
#include "itkObjectFactory.h"

#include <array>
#include <cstdint>
#include <vector>

namespace itk
{
/** \class GradientOctree
 * \brief Empty-space structure of a thresholded gradient volume, for skipping
 * along rays: a grid of occupancy cells, each cell's distance to the nearest
 * occupied one and, for VGR, the occupied cells' gradient bricks.
 *
 * Cells are cubes of BaseBlockSize^3 voxels (one level: the distance field
 * below took the place of an octree's upper levels). A cell is
 * "occupied" when any non-zero gradient voxel lies within the cell grown by
 * one voxel on every side, so a trilinear sample whose floor index lies in an
 * empty cell is exactly zero. Cells are addressed in the CT's continuous
 * index space.
 *
 * \ingroup SpineRegVolumeGradient
 */
class SpineRegVolumeGradient_EXPORT GradientOctree
{
public:
  /** Builds the cells from a per-voxel "non-zero" flag.
   * \param nonZero one byte per voxel (x fastest), non-zero where the gradient is kept.
   * \param size the volume size in voxels.
   * \param baseBlockSize edge of a cell in voxels (>= 1).
   * \param gradient optional: 3 floats per voxel (x fastest), zero where
   * nonZero is 0; given, the occupied cells' bricks are built (see HasBricks). */
  void
  Build(const std::vector<std::uint8_t> &    nonZero,
        const std::array<SizeValueType, 3> & size,
        unsigned int                         baseBlockSize = 4,
        const float *                        gradient = nullptr);

  /** True once Build() ran. */
  bool
  IsBuilt() const
  {
    return !m_Occupied.empty();
  }

  /** Chessboard distance, in cells, from the cell at `cell`
   * (cell coordinates, not voxels) to the nearest occupied cell: 0 if
   * that cell is occupied, at most 255 (also when no cell is occupied). Every
   * cell whose coordinates differ from `cell` by less than the
   * distance along each axis is empty, so a ray in an empty cell can leave the
   * whole cube of (2 distance - 1)^3 cells centred on it in one step. */
  unsigned int
  EmptyDistance(const std::array<long, 3> & cell) const
  {
    return m_Distance[(cell[2] * m_CellGridSize[1] + cell[1]) * m_CellGridSize[0] + cell[0]];
  }
  /** The distances above, one byte per cell, x fastest, on a grid of
   * GetCellGridSize() cells. */
  const std::uint8_t *
  GetEmptyDistanceBuffer() const
  {
    return m_Distance.data();
  }
  /** Size of the cell grid. */
  const std::array<SizeValueType, 3> &
  GetCellGridSize() const
  {
    return m_CellGridSize;
  }

  /** Bricks: with the gradient given to Build(), every occupied cell
   * keeps a copy of its gradient voxels grown by one voxel on the upper side
   * ((BaseBlockSize + 1)^3 voxels, 3 floats each, x fastest; zero outside the
   * volume), so that a trilinear sample whose floor index lies in the cell
   * reads one contiguous block instead of the dense volume (VGR's rays stay
   * in cache). BrickOfCell() is the brick of a cell (linear cell
   * index, x fastest) or -1 for an empty cell; the brick's mask has one bit
   * per voxel v of the cell (local index, x fastest), set when one of the
   * eight voxels v + {0, 1}^3 is non-zero, i.e. when a trilinear sample with
   * floor index v can be non-zero. */
  bool
  HasBricks() const
  {
    return !m_BrickOfCell.empty();
  }
  std::int32_t
  BrickOfCell(SizeValueType cellLinearIndex) const
  {
    return m_BrickOfCell[cellLinearIndex];
  }
  const std::int32_t *
  GetBrickOfCellBuffer() const
  {
    return m_BrickOfCell.data();
  }
  /** Gradient voxels of brick b (3 (BaseBlockSize + 1)^3 floats). */
  const float *
  GetBrick(std::int32_t b) const
  {
    return m_BrickData.data() + static_cast<size_t>(b) * m_BrickFloats;
  }
  /** Non-zero trilinear cells of brick b (GetBrickMaskWords() words). */
  const std::uint64_t *
  GetBrickMask(std::int32_t b) const
  {
    return m_BrickMasks.data() + static_cast<size_t>(b) * m_BrickMaskWords;
  }
  unsigned int
  GetBrickMaskWords() const
  {
    return m_BrickMaskWords;
  }
  SizeValueType
  GetNumberOfBricks() const
  {
    return m_BrickFloats ? m_BrickData.size() / m_BrickFloats : 0;
  }

  /** Index box (inclusive) of the non-zero voxels given to Build(); false
   * (and nothing set) when there is none. */
  bool
  GetNonZeroIndexBox(std::array<long, 3> & lower, std::array<long, 3> & upper) const
  {
    if (m_NonZeroLower[0] > m_NonZeroUpper[0])
    {
      return false;
    }
    lower = m_NonZeroLower;
    upper = m_NonZeroUpper;
    return true;
  }

  /** True when the cell containing the voxel is occupied.
   * \param index a voxel index inside the volume. */
  bool
  IsOccupied(const std::array<long, 3> & index) const;

  unsigned int
  GetBaseBlockSize() const
  {
    return m_BaseBlockSize;
  }
  /** Fraction of cells that are empty. */
  double
  GetEmptyFraction() const;
  /** Bytes held (occupancy, distances, bricks). */
  SizeValueType
  GetMemorySize() const;

private:
  std::array<SizeValueType, 3> m_CellGridSize{ { 0, 0, 0 } };
  std::vector<std::uint8_t>    m_Occupied;
  std::vector<std::uint8_t>    m_Distance;
  std::array<long, 3>          m_NonZeroLower{ { 0, 0, 0 } };
  std::array<long, 3>          m_NonZeroUpper{ { -1, -1, -1 } };
  std::vector<std::int32_t>    m_BrickOfCell;
  std::vector<float>           m_BrickData;
  std::vector<std::uint64_t>   m_BrickMasks;
  SizeValueType                m_BrickFloats{ 0 };
  unsigned int                 m_BrickMaskWords{ 0 };
  std::array<SizeValueType, 3> m_VolumeSize{ { 0, 0, 0 } };
  unsigned int                 m_BaseBlockSize{ 4 };
};

/** One significant gradient voxel: CT physical position (mm) and the
 * physical-space gradient of the attenuation (1/mm^2). Packed, 24 bytes. */
struct SignificantVoxel
{
  float Position[3];
  float Gradient[3];
};

/** \class GradientVolume
 * \brief What GradientVolumeFilter produces, bundled for the renderers and
 * the metric: the dense thresholded gradient image (for VGR), the windowed
 * attenuation image (for VRT), the compact significant-voxel list (for VGC)
 * and the empty-block cells (for VGR skipping; their bricks only where VGR
 * was asked for, GradientVolumeFilter::BuildBricks).
 *
 * All images share the CT's grid (origin, spacing, direction).
 *
 * A DataObject, so that it can be GradientVolumeFilter's output 1 in a
 * pipeline: a consumer that holds it (VolumeGradientRenderingFilter's input,
 * the metric's Initialize()) updates the filter when it is out of date. It
 * has no regions: it is produced whole, as ITK's DataObjectDecorator, whose
 * DataObject defaults (requested region = everything) it keeps.
 *
 * \ingroup SpineRegVolumeGradient
 */
class SpineRegVolumeGradient_EXPORT GradientVolume : public DataObject
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(GradientVolume);

  using Self = GradientVolume;
  using Superclass = DataObject;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;
  itkNewMacro(Self);
  itkTypeMacro(GradientVolume, DataObject);

  using AttenuationImageType = Image<float, 3>;
  using GradientPixelType = CovariantVector<float, 3>;
  using GradientImageType = Image<GradientPixelType, 3>;
  using VoxelListType = std::vector<SignificantVoxel>;

  /** Dense gradient (zero where not significant); may be null if not kept. */
  GradientImageType::Pointer GradientImage;
  /** Windowed attenuation mu (1/mm); may be null if not kept. */
  AttenuationImageType::Pointer AttenuationImage;
  /** Significant voxels in raster order (z slowest). */
  VoxelListType Voxels;
  /** Empty-block cells of GradientImage (with bricks when built for VGR). */
  GradientOctree Octree;
  /** Magnitude threshold used (1/mm^2) and the largest magnitude seen. */
  double Threshold{ 0.0 };
  double MaximumMagnitude{ 0.0 };
  /** Voxels that were eligible (inside the mask, or all). */
  SizeValueType NumberOfEligibleVoxels{ 0 };

  /** Bytes of the significant-voxel list. */
  SizeValueType
  GetVoxelListMemorySize() const
  {
    return static_cast<SizeValueType>(Voxels.size() * sizeof(SignificantVoxel));
  }
  /** Bytes the dense gradient image takes (12 per voxel), whether kept or not. */
  SizeValueType DenseGradientMemorySize{ 0 };

  /** Empties the bundle (no images, no voxels, no cells; the pipeline calls
   * it before the source regenerates it). */
  void
  Initialize() override;
  /** Copies the bundle of another GradientVolume (the images are shared, the
   * voxel list and the cells copied); throws for another DataObject type. */
  void
  Graft(const DataObject * data) override;

protected:
  GradientVolume() = default;
  ~GradientVolume() override = default;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;
};

} // namespace itk

#endif
