// A widget that shows one image on a neutral dark background: fitted to the widget (aspect kept)
// until the user zooms with the wheel; drag pans, double-click fits again.
#pragma once

#include <QImage>
#include <QPointF>
#include <QString>
#include <QWidget>

namespace pelt::app {

class ImageView : public QWidget {
    Q_OBJECT
public:
    explicit ImageView(QWidget* parent = nullptr);

    // Shows `image`. A new size fits it to the widget; the same size keeps the zoom, so a
    // recomputed depth view replaces the old one in place.
    void setImage(const QImage& image);
    const QImage& image() const { return image_; }
    // Shown centred while there is no image.
    void setPlaceholderText(const QString& text);
    void fitToWindow();
    // Screen pixels per image pixel, as now displayed.
    double displayScale() const;

    QSize sizeHint() const override { return {640, 480}; }
    QSize minimumSizeHint() const override { return {160, 120}; }

protected:
    void paintEvent(QPaintEvent* event) override;
    void wheelEvent(QWheelEvent* event) override;
    void mousePressEvent(QMouseEvent* event) override;
    void mouseMoveEvent(QMouseEvent* event) override;
    void mouseReleaseEvent(QMouseEvent* event) override;
    void mouseDoubleClickEvent(QMouseEvent* event) override;

private:
    // Where the image lies in widget coordinates.
    QRectF imageRect() const;

    QImage image_;    // as given (what image() returns)
    QImage display_;  // premultiplied copy: the format QPainter draws fastest
    QImage scaled_;   // display_ smoothly reduced to the current on-screen size
    QString placeholder_;
    bool fit_ = true;       // follow the widget size until the user zooms
    double scale_ = 1.0;    // used when !fit_
    QPointF origin_;        // widget position of image pixel (0, 0) when !fit_
    bool dragging_ = false;
    QPointF dragFrom_;
};

}  // namespace pelt::app
